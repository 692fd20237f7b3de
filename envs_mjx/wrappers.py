"""N copies of a task under vmap, with a time limit and an autoreset that draws a fresh episode every time.

Unlike brax's AutoResetWrapper (and MuJoCo Playground's), a finished env is not rewound to a cached first state:
each slot keeps its own key and calls `reset` with a new subkey, so every episode has a new goal/position. The
step that ends an episode returns the reset observation in `obs`, and the true last observation in
`info['final_obs']`, with `info['termination']` (task ended: no bootstrap) and `info['truncation']` (time limit:
bootstrap from final_obs) kept apart; `done` is their union.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper


def _where(mask: jax.Array, a, b):
    """Per-env select on pytrees whose leaves lead with the env axis."""

    def sel(x, y):
        return jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree_util.tree_map(sel, a, b)


class AutoResetBatchEnv(Wrapper):
    """`reset(key) -> State` and `step(state, actions) -> State` over `num_envs` envs (leading axis).

    info keys added: key (per-env PRNG key), steps, termination, truncation, final_obs, episode_return,
    episode_length (of the running episode), final_return / final_length (of the episode that ended on this
    step; meaningful where done), and final_success (metrics['success'] on that step).

    reset_every_step: draw the reset states of all envs on every step and select the finished ones, instead of
    a `lax.cond` that skips that work where no env finished. The same states; no conditional left, whose
    predicate a GPU would copy to the host and wait on every step, for a reset's work on every step (positions
    only: kinematics and com_pos, envs_mjx/base.py).
    """

    def __init__(self, env: Env, num_envs: int, episode_length: int | None = None, reset_every_step: bool = False):
        super().__init__(env)
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = num_envs
        self.reset_every_step = reset_every_step
        self.episode_length = int(episode_length if episode_length is not None else env.episode_length)
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")

    def _reset_slots(self, keys: jax.Array) -> tuple[State, jax.Array]:
        keys, sub = jnp.split(jax.vmap(jax.random.split)(keys), 2, axis=1)
        return jax.vmap(self.env.reset)(sub[:, 0]), keys[:, 0]

    def reset(self, rng: jax.Array) -> State:
        state, keys = self._reset_slots(jax.random.split(rng, self.num_envs))
        zeros = jnp.zeros(self.num_envs, jnp.float32)
        info = dict(state.info)
        info.update(
            key=keys,
            steps=jnp.zeros(self.num_envs, jnp.int32),
            termination=zeros,
            truncation=zeros,
            final_obs=state.obs,
            episode_return=zeros,
            episode_length=jnp.zeros(self.num_envs, jnp.int32),
            final_return=zeros,
            final_length=jnp.zeros(self.num_envs, jnp.int32),
            final_success=zeros,
        )
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        own = {k: state.info[k] for k in _OWN_KEYS}
        inner = state.replace(info={k: v for k, v in state.info.items() if k not in _OWN_KEYS})
        nxt = jax.vmap(self.env.step)(inner, action)

        steps = own["steps"] + 1
        termination, reward = nxt.done, nxt.reward
        truncation = ((steps >= self.episode_length) & (nxt.done == 0)).astype(jnp.float32)
        done = jnp.maximum(termination, truncation)
        ep_return = own["episode_return"] + reward
        ep_length = own["episode_length"] + 1

        # Reset work is skipped on steps where no env finished (every step but the last for fixed-length tasks).
        def with_resets(_):
            fresh, new_keys = self._reset_slots(own["key"])
            return _where(done > 0, fresh, nxt), jnp.where(done[:, None] > 0, new_keys, own["key"])

        if self.reset_every_step:
            after, keys = with_resets(None)
        else:
            after, keys = jax.lax.cond(jnp.any(done > 0), with_resets, lambda _: (nxt, own["key"]), None)

        is_done = done > 0
        info = dict(after.info)
        info.update(
            key=keys,
            steps=jnp.where(is_done, 0, steps),
            termination=termination,
            truncation=truncation,
            final_obs=nxt.obs,
            episode_return=jnp.where(is_done, 0.0, ep_return),
            episode_length=jnp.where(is_done, 0, ep_length),
            final_return=ep_return,
            final_length=ep_length,
            final_success=nxt.metrics["success"],
        )
        # reward and metrics belong to the transition just made, not to the reset state.
        return after.replace(reward=reward, done=done, metrics=nxt.metrics, info=info)


_OWN_KEYS = (
    "key", "steps", "termination", "truncation", "final_obs", "episode_return", "episode_length",
    "final_return", "final_length", "final_success",
)


class ActionRepeatBatchEnv(Wrapper):
    """Holds each action for `repeat` steps of an `AutoResetBatchEnv`, summing the rewards (SAC + ActRepeat).

    An env whose episode ends inside the repeat is frozen for the rest of it, so the returned state holds that
    episode's final_obs / termination / truncation and the reset observation of the next one, exactly as a single
    step would. The time limit stays in env steps. info['env_steps'] counts the steps each env really made.
    """

    def __init__(self, env: AutoResetBatchEnv, repeat: int):
        super().__init__(env)
        if repeat < 1:
            raise ValueError(f"action repeat must be >= 1, got {repeat}")
        self.repeat = repeat
        self.num_envs = env.num_envs

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        return state.replace(info={**state.info, "env_steps": jnp.zeros(self.num_envs, jnp.int32)})

    def step(self, state: State, action: jax.Array) -> State:
        inner = state.replace(info={k: v for k, v in state.info.items() if k != "env_steps"})

        def body(carry, _):
            s, reward, ended, steps = carry
            nxt = self.env.step(s, action)
            live = ended == 0
            s = _where(live, nxt, s)
            reward = reward + jnp.where(live, nxt.reward, 0.0)
            steps = steps + live.astype(jnp.int32)
            ended = jnp.where(live, nxt.done, ended)
            return (s, reward, ended, steps), None

        zeros = jnp.zeros_like(state.reward)  # the envs of this state (a device's share, when sharded)
        init = (inner, zeros, zeros, jnp.zeros(zeros.shape, jnp.int32))
        (s, reward, ended, steps), _ = jax.lax.scan(body, init, None, length=self.repeat)
        return s.replace(reward=reward, done=ended, info={**s.info, "env_steps": steps})
