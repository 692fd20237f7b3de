"""Deterministic evaluation: N fresh episodes in parallel, the policy's mean action (tanh of the mean).

Each of the N env slots plays exactly one episode (its first); success is the task's success on the step the
episode ended: for Pusher/Reacher the goal condition at the final step, for GoalTask/KickBall reaching the goal
(the episode ends there).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

import envs_mjx


def make_evaluator(env: envs_mjx.MjxEnv, agent, num_episodes: int, action_repeat: int = 1, jit: bool = True):
    """A jitted (or, with jit=False, a plain, to vmap) `evaluate(agent_state, key) -> metrics` over
    `num_episodes` fresh episodes."""
    if num_episodes < 1:
        raise ValueError(f"eval episodes must be >= 1, got {num_episodes}")
    benv = envs_mjx.AutoResetBatchEnv(env, num_episodes)
    if action_repeat > 1:
        benv = envs_mjx.ActionRepeatBatchEnv(benv, action_repeat)
    steps = math.ceil(env.episode_length / action_repeat)

    def evaluate(agent_state, key):
        def act(s, carry, k):
            return agent.act(agent_state, carry, s.obs, k, False, deterministic=True)

        def observe(carry, s, action, nxt):
            return agent.observe(agent_state, carry, s.obs, action, nxt)[0]

        seen, succ, length, ret, _ = first_episodes(benv, act, observe, agent.init_carry(num_episodes), key, steps)
        return {"success_rate": jnp.mean(succ), "return_mean": jnp.mean(ret), "return_std": jnp.std(ret),
                "episode_length": jnp.mean(length), "finished": jnp.mean(seen.astype(jnp.float32)),
                "success": succ, "returns": ret}

    return jax.jit(evaluate) if jit else evaluate


def first_episodes(benv, act, observe, carry, key: jax.Array, steps: int):
    """(finished, success, length, return) of the first episode of each slot of `benv` over `steps` steps, and the
    last carry. `act(state, carry, key) -> (action, carry)` picks the actions, `observe(carry, state, action, next)
    -> carry` follows them; success is `final_success` on the step the slot's first episode ended."""
    k_reset, k_act = jax.random.split(key)
    state = benv.reset(k_reset)
    zeros = jnp.zeros(benv.num_envs, jnp.float32)

    def body(c, k):
        s, carry, seen, ret, succ, length = c
        action, carry = act(s, carry, k)
        nxt = benv.step(s, action)
        carry = observe(carry, s, action, nxt)
        first = (nxt.done > 0) & ~seen
        ret = jnp.where(first, nxt.info["final_return"], ret)
        succ = jnp.where(first, nxt.info["final_success"], succ)
        length = jnp.where(first, nxt.info["final_length"].astype(jnp.float32), length)
        return (nxt, carry, seen | first, ret, succ, length), None

    init = (state, carry, jnp.zeros(benv.num_envs, bool), zeros, zeros, zeros)
    (_, carry, seen, ret, succ, length), _ = jax.lax.scan(body, init, jax.random.split(k_act, steps))
    return seen, succ, length, ret, carry


def eval_key(seed: int, env_steps: int) -> jax.Array:
    """The key of the evaluation at `env_steps` of a run of `seed`: a function of those two alone, so that a
    resumed run, and a run inside a sweep, evaluate as the same run trained unbroken and alone."""
    return jax.random.fold_in(jax.random.PRNGKey(seed + 1), env_steps)


def binomial_ci(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for a success rate (95% by default); sound at 0% and 100% too."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def eval_summary(m: dict, n: int) -> dict:
    """An evaluator's output (on the host) over n episodes as a run's eval_* fields of metrics.jsonl."""
    lo, hi = binomial_ci(float(m["success"].sum()), n)
    return {"success_rate": float(m["success_rate"]), "success_ci": [round(lo, 4), round(hi, 4)],
            "return_mean": float(m["return_mean"]), "return_std": float(m["return_std"]),
            "episode_length": float(m["episode_length"]), "episodes": n}


def make_option_rollout(env: envs_mjx.MjxEnv, agent, num_envs: int, steps: int | None = None,
                        same_start: bool = False):
    """A jitted `rollout(agent_state, options [num_envs, D], key)` that holds each env's option for a whole episode
    (the worker deterministic, the clock still cycling every K steps), for option pictures and option checks;
    with same_start, from one initial state. No autoreset: the last state of an episode is kept (an env that
    terminates early keeps stepping, and plots cut it at its first done).
    Returns obs [T + 1, N, obs], actions [T, N, act], body and site positions xpos / site_xpos [T + 1, N, n, 3]
    and done [T, N]."""
    steps = steps or env.episode_length
    reset, step = jax.vmap(env.reset), jax.vmap(env.step)

    def rollout(agent_state, options, key):
        k_reset, k_act = jax.random.split(key)
        keys = jax.random.split(k_reset, num_envs)
        state = reset(jnp.broadcast_to(keys[:1], keys.shape) if same_start else keys)
        carry = agent.init_carry(num_envs)

        def body(c, k):
            s, carry = c
            action, carry = agent.act(agent_state, carry, s.obs, k, False, deterministic=True, option=options)
            nxt = step(s, action)
            seen = nxt.replace(info={**nxt.info, "termination": nxt.done, "final_obs": nxt.obs})
            carry, _ = agent.observe(agent_state, carry, s.obs, action, seen)
            d = nxt.pipeline_state
            return (nxt, carry), (nxt.obs, action, d.xpos, d.site_xpos, nxt.done)

        (_, _), (obs, actions, xpos, site_xpos, done) = jax.lax.scan(body, (state, carry),
                                                                     jax.random.split(k_act, steps))
        d0 = state.pipeline_state
        return {"obs": jnp.concatenate([state.obs[None], obs]), "actions": actions,
                "xpos": jnp.concatenate([d0.xpos[None], xpos]),
                "site_xpos": jnp.concatenate([d0.site_xpos[None], site_xpos]), "done": done}

    return jax.jit(rollout)
