"""One compiled rollout per task, shared by every test (MJX compiles in tens of seconds on 2 cores).

`run(key, actions, scripted)` resets N envs with AutoResetBatchEnv and steps them T times; at each step the
action is the scripted controller's where `scripted` is set for that env, else actions[t]. It returns the
per-step arrays the tests inspect.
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
def compiled(name: str):
    env = envs_mjx.make(name)
    batch = envs_mjx.AutoResetBatchEnv(env, N_ENVS)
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


def rollout(name: str, key, actions=None, scripted=False):
    env, _, run = compiled(name)
    t = steps_for(env)
    if actions is None:
        actions = jnp.zeros((t, N_ENVS, env.action_size), jnp.float32)
    scripted = jnp.broadcast_to(jnp.asarray(scripted), (N_ENVS,))
    return run(key, actions, scripted)
