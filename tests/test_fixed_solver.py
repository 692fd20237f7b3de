"""What a GPU would wait on inside a training chunk, and the options that remove it: MJX's solver loop as a scan
(envs_mjx/fixed_solver.py, `fixed_solver_loop=True`: no data-dependent loop left) and the autoreset without its
conditional (`loop.reset_every_step`). That both change nothing else, the same physics and the same episodes, is
tests/test_envs.py's, beside the rollouts they are compared with."""

import jax
import pytest

import envs_mjx
from experiments.bench.common import count_primitives
from hidio_jax import config as config_lib
from hidio_jax.experiment import build


def batch_rollout(env, steps: int = 12, n: int = 4):
    def run(key):
        k_reset, k_act = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, n))
        actions = jax.random.uniform(k_act, (steps, n, env.action_size), minval=-1.0, maxval=1.0)
        step = jax.vmap(env.step)

        def body(s, a):
            s = step(s, a)
            return s, s.pipeline_state.qpos

        return jax.lax.scan(body, state, actions)[1]

    return run


@pytest.mark.parametrize("name", ["reacher", "pusher", "goal_task", "kick_ball"])
def test_no_while_loop_is_left_in_reset_or_step(name):
    key = jax.random.PRNGKey(0)
    fixed = jax.make_jaxpr(batch_rollout(envs_mjx.make(name, fixed_solver_loop=True)))(key)
    assert count_primitives(fixed, "while") == 0
    assert count_primitives(fixed, "scan") > 0
    # The count sees mjx's own loop where it is left in: the check can fail.
    own = jax.make_jaxpr(batch_rollout(envs_mjx.make(name, fixed_solver_loop=False)))(key)
    assert count_primitives(own, "while") == 1  # the substep's solve (a reset computes positions only)


@pytest.mark.parametrize("algo", ["sac", "sac_actrepeat", "hidio"])
def test_with_the_scan_a_training_chunk_waits_on_the_host_only_at_the_autoreset(algo):
    # On a GPU, XLA copies the predicate of a data-dependent while loop (every iteration) or of an unbatched
    # conditional to the host and waits. With the solver loop as a scan and the updates selecting instead of
    # branching (sac.update_if), what is left is the autoreset's skip of reset work on steps where no env
    # finished, one conditional per env step (envs_mjx/wrappers.py). Traced only, from the state's shapes.
    def waits(fixed: bool, reset_every_step: bool = False) -> tuple[int, int]:
        small = {"loop.num_envs": 4, "loop.rollout_length": 3, "loop.updates_per_iteration": 2,
                 "loop.iterations_per_call": 2, "loop.replay_size": 1024, "sac.batch_size": 8,
                 "loop.reset_every_step": reset_every_step}
        cfg = config_lib.experiment_config("reacher", algo, small, env_overrides={"fixed_solver_loop": fixed})
        trainer = build(cfg).trainer
        jaxpr = jax.make_jaxpr(trainer._chunk)(jax.eval_shape(trainer.init, jax.random.PRNGKey(0)))
        return count_primitives(jaxpr, "while"), count_primitives(jaxpr, "cond")

    assert waits(fixed=True) == (0, 1)
    assert waits(fixed=False) == (1, 1)  # mjx's own loop, in the step's solve
    if algo == "sac":  # and with the reset drawn on every step, nothing is left to wait on
        assert waits(fixed=True, reset_every_step=True) == (0, 0)
