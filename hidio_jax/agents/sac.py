"""Flat SAC (the paper's SAC baseline; with loop.action_repeat = 3, SAC + ActRepeat) as an `Agent`.

With action repeat the agent's transition spans `repeat` env steps with the rewards summed, and it discounts
by gamma per agent step, as the reference's repeat wrapper makes a new env with its own steps.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from hidio_jax import normalizer
from hidio_jax import replay as rb
from hidio_jax.sac import SAC, Batch, SACState


@dataclasses.dataclass(frozen=True)
class SACAgent:
    learner: SAC
    obs_size: int
    action_size: int
    gamma: float
    batch_size: int
    normalize_observations: bool = False

    @classmethod
    def from_config(cls, cfg, obs_size: int, action_size: int) -> SACAgent:
        return cls(SAC.from_config(cfg.sac, action_size), obs_size, action_size, cfg.sac.gamma, cfg.sac.batch_size,
                   cfg.sac.normalize_observations)

    def with_devices(self, axis: str, devices: int) -> SACAgent:
        """This agent as one of `devices` data-parallel replicas: its share of the batch, gradients averaged."""
        return dataclasses.replace(self, batch_size=self.batch_size // devices,
                                   learner=dataclasses.replace(self.learner, axis_name=axis))

    def init(self, key: jax.Array) -> SACState:
        state = self.learner.init(key, jnp.zeros((1, self.obs_size)), jnp.zeros((1, self.action_size)))
        return state.replace(obs_norm=normalizer.init(self.obs_size)) if self.normalize_observations else state

    def init_carry(self, num_envs: int):
        return ()

    def act(self, state: SACState, carry, obs, key, random, deterministic: bool = False):
        """Actions for a batch of observations; uniform in [-1, 1] where `random` (warm-up)."""
        k_pi, k_rand = jax.random.split(key)
        action = self.learner.act(state.actor_params, normalizer.normalize(state.obs_norm, obs), k_pi, deterministic)
        if not deterministic:
            uniform = jax.random.uniform(k_rand, action.shape, minval=-1.0, maxval=1.0)
            action = jnp.where(random, uniform, action)
        return action, carry

    def observe(self, state, carry, obs, action, nxt):
        """The replay record of one step; bootstrapping uses the true last observation (info['final_obs'])."""
        record = {"obs": obs, "action": action, "reward": nxt.reward, "next_obs": nxt.info["final_obs"],
                  "termination": nxt.info["termination"]}
        return carry, record

    def step_stats(self, record) -> dict:
        return {}

    def update_obs_stats(self, state: SACState, records) -> SACState:
        """The observation statistics with a rollout's records [T, N, ...] added (a no-op with them off)."""
        return state.replace(obs_norm=normalizer.update(state.obs_norm, records["obs"], self.learner.axis_name))

    def with_env_steps(self, state: SACState, env_steps) -> SACState:
        return state

    def init_replay(self, record, rows: int) -> rb.Replay:
        return rb.init(record, rows)

    def insert(self, replay: rb.Replay, records) -> rb.Replay:
        return rb.insert(replay, records)

    def can_train(self, replay: rb.Replay):
        return replay.size >= 1

    def sample(self, state: SACState, replay: rb.Replay, key: jax.Array):
        """The replay gathers of one update (the loop may draw an iteration's at once: loop.presample)."""
        return rb.sample(replay, key, self.batch_size)

    def learn(self, state: SACState, s, key: jax.Array):
        s = normalizer.normalize_transitions(state.obs_norm, s)  # the replay holds raw observations
        batch = Batch(s["obs"], s["action"], s["reward"], self.gamma * (1.0 - s["termination"]), s["next_obs"])
        return self.learner.update(state, batch, key)

    def update(self, state: SACState, replay: rb.Replay, key: jax.Array):
        k_sample, k_learn = jax.random.split(key)
        return self.learn(state, self.sample(state, replay, k_sample), k_learn)

    def policy_params(self, state: SACState):
        """What acting needs: the actor, and the observation statistics where they are on."""
        return {"actor": state.actor_params, **normalizer.in_policy(state.obs_norm)}

    def with_policy(self, state: SACState, policy) -> SACState:
        return state.replace(actor_params=policy["actor"], obs_norm=policy.get("obs_norm", state.obs_norm))
