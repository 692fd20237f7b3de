"""One compiled rollout per task (and variant), shared by every test (MJX compiles in tens of seconds on 2 cores):
in this process by `compiled`'s cache, across the session's processes by its compilation cache (tests/conftest.py),
since the same task and variant give the same program wherever it is built.

`run(key, actions, scripted)` resets N envs with AutoResetBatchEnv and steps them T times; at each step the
action is the scripted controller's where `scripted` is set for that env, else actions[t]. It returns the
per-step arrays the tests inspect. Variants: the task's `fixed_solver_loop` and `integrator` (None: its default),
the wrapper's `reset_every_step`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

import envs_mjx
from envs_mjx.scripted import POLICIES

N_ENVS = 16


def steps_for(env) -> int:
    # Two full episodes and one step more: enough to see two autoresets of every slot.
    return 2 * env.episode_length + 1


@functools.cache
def compiled(name: str, fixed_solver_loop: bool | None = None, reset_every_step: bool = False,
             integrator: str | None = None):
    # None: the task's default (the arms run the solver loop as a scan, the diff-drive tasks MJX's own loop)
    overrides = {"fixed_solver_loop": fixed_solver_loop, "integrator": integrator}
    env = envs_mjx.make(name, **{k: v for k, v in overrides.items() if v is not None})
    batch = envs_mjx.AutoResetBatchEnv(env, N_ENVS, reset_every_step=reset_every_step)
    policy = POLICIES[name]

    def run(key, actions, scripted):
        state = batch.reset(key)

        def body(s, a):
            scripted_a = jax.vmap(lambda st: policy(env, st))(s)
            act = jnp.where(scripted[:, None], scripted_a, a)
            nxt = batch.step(s, act)
            out = {
                "obs": nxt.obs,
                "reward": nxt.reward,
                "done": nxt.done,
                "termination": nxt.info["termination"],
                "truncation": nxt.info["truncation"],
                "final_obs": nxt.info["final_obs"],
                "success": nxt.metrics["success"],
                "nonfinite_action": nxt.metrics["nonfinite_action"],
                "nonfinite_physics": nxt.metrics["nonfinite_physics"],
                "qpos": nxt.pipeline_state.qpos,
                "mocap_pos": nxt.pipeline_state.mocap_pos,
            }
            return nxt, out

        final, traj = jax.lax.scan(body, state, actions)
        return state, final, traj

    return env, batch, jax.jit(run)


def rollout(name: str, key, actions=None, scripted=False, fixed_solver_loop=None, reset_every_step=False,
            integrator=None):
    env, _, run = compiled(name, fixed_solver_loop=fixed_solver_loop, reset_every_step=reset_every_step,
                           integrator=integrator)
    t = steps_for(env)
    if actions is None:
        actions = jnp.zeros((t, N_ENVS, env.action_size), jnp.float32)
    scripted = jnp.broadcast_to(jnp.asarray(scripted), (N_ENVS,))
    return run(key, actions, scripted)
