"""What a GPU would wait on inside a training chunk, and the options that remove it: MJX's solver loop as a scan
(envs_mjx/fixed_solver.py, `fixed_solver_loop=True`: no data-dependent loop left) and the autoreset without its
conditional (`loop.reset_every_step`). That both change nothing else, the same physics and the same episodes, is
tests/test_envs.py's, beside the rollouts they are compared with."""

import dataclasses

import jax
import pytest

import envs_mjx
from experiments.bench.common import count_primitives
from hidio_jax import config as config_lib
from hidio_jax.experiment import build


def reset_then_step(env):
    """One env's reset and one step from it: what a batched rollout repeats (vmap keeps a while loop a while loop,
    with a batched predicate), traced in a third of a batched scan's time."""
    def run(key):
        state = env.reset(key)
        return env.step(state, jax.random.uniform(key, (env.action_size,), minval=-1.0, maxval=1.0)).pipeline_state

    return run


@pytest.mark.parametrize("name", ["reacher", "pusher", "goal_task", "kick_ball"])
def test_no_while_loop_is_left_in_reset_or_step(name):
    key = jax.random.PRNGKey(0)
    fixed = jax.make_jaxpr(reset_then_step(envs_mjx.make(name, fixed_solver_loop=True)))(key)
    assert count_primitives(fixed, "while") == 0
    assert count_primitives(fixed, "scan") > 0  # the solver's loop, as a scan
    # The count sees mjx's own loop where it is left in: the check can fail.
    own = jax.make_jaxpr(reset_then_step(envs_mjx.make(name, fixed_solver_loop=False)))(key)
    # The substep's solve (a reset computes positions only); Reacher's RK4 solves again in its stages' scan.
    assert count_primitives(own, "while") == (2 if name == "reacher" else 1)


@pytest.mark.parametrize(("task", "algo"), [("pusher", "sac"), ("pusher", "sac_actrepeat"), ("pusher", "hidio"),
                                           ("reacher", "hidio")])
def test_an_arm_training_chunk_on_a_gpu_waits_on_the_host_nowhere(task, algo):
    # On a GPU, XLA copies the predicate of a data-dependent while loop (every iteration) or of an unbatched
    # conditional to the host and waits. The updates select instead of branching (sac.update_if); the arms run
    # the solver loop as a scan and so, on a GPU by default, draw the reset on every step instead of the
    # autoreset's conditional (loop.reset_every_step None, the next test). Traced only, from the state's shapes.
    def waits(fixed: bool, reset_every_step: bool) -> tuple[int, int]:
        small = {"loop.num_envs": 4, "loop.rollout_length": 3, "loop.updates_per_iteration": 2,
                 "loop.iterations_per_call": 2, "loop.replay_size": 1024, "sac.batch_size": 8,
                 "loop.reset_every_step": reset_every_step}
        # Reacher's RK4 holds jnp.diagonal's dispatch on the platform, a cond that lowering removes (count_primitives).
        cfg = config_lib.experiment_config(task, algo, small, env_overrides={"fixed_solver_loop": fixed})
        trainer = build(cfg).trainer
        jaxpr = jax.make_jaxpr(trainer._chunk)(jax.eval_shape(trainer.init, jax.random.PRNGKey(0)))
        return count_primitives(jaxpr, "while"), count_primitives(jaxpr, "cond")

    assert waits(fixed=True, reset_every_step=True) == (0, 0)
    # The counts see what the options remove: the autoreset's conditional, one per env step ...
    assert waits(fixed=True, reset_every_step=False) == (0, 1)
    # ... and MJX's own solver loop, its while_loop (GoalTask's and KickBall's default; Reacher's RK4 solves in its
    # stages' scan too).
    assert waits(fixed=False, reset_every_step=False) == (2 if task == "reacher" else 1, 1)


def test_the_reset_is_drawn_every_step_by_default_on_a_gpu_where_the_solver_loop_is_a_scan():
    tasks = {n: envs_mjx.config_class(n)() for n in envs_mjx.NAMES}
    on_gpu = {n: config_lib.resets_every_step(None, t, "gpu") for n, t in tasks.items()}
    assert on_gpu == {"pusher": True, "reacher": True, "goal_task": False, "kick_ball": False}
    assert not any(config_lib.resets_every_step(None, t, "cpu") for t in tasks.values())
    assert config_lib.resets_every_step(False, tasks["reacher"], "gpu") is False  # a setting wins
    assert config_lib.resets_every_step(True, tasks["goal_task"], "cpu") is True
    scan = dataclasses.replace(tasks["goal_task"], fixed_solver_loop=True)
    assert config_lib.resets_every_step(None, scan, "gpu") is True

    # experiment_config resolves it for this machine (a CPU here), so that config.json says what ran.
    def every(name, overrides=None, env_overrides=None):
        return config_lib.experiment_config(name, "sac", overrides, env_overrides).loop.reset_every_step

    assert every("reacher") is (jax.default_backend() != "cpu")
    assert every("goal_task") is False
    assert every("reacher", {"loop.reset_every_step": "true"}) is True
    assert every("reacher", {"loop.reset_every_step": "false"}) is False
