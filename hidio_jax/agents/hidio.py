"""HIDIO (HIDIO.md): a scheduler SAC over options u in [-1, 1]^D every K steps, a worker SAC on the intrinsic
reward of a discriminator that recognises u from the worker's sub-trajectory, all three trained together.

Acting, per env (an `OptionCarry`): at an option start (every K steps and at every episode start) the scheduler
picks u from the raw observation; at step k the worker sees the option so far, newest first: states
[s_k, ..., s_0, 0...], actions [a_{k-1}, ..., a_0, 0...], steps left K-1-k, and u.

Replay: every env step goes to the shared time-major step buffer with its option u and clock k; an option's
sub-trajectory is then the window of rows t-k .. t of one env, rebuilt at training time into exactly the input
the worker acted on. Option transitions (s_{h,0}, u, R_h, gamma^(k+1) * (1 - terminated), s_{h+1,0}) go to a
per-env ring of their own as options end.

One update: a batch of step windows trains the discriminator and, with rewards relabelled by the discriminator's
current parameters, the worker; a batch of option transitions trains the scheduler (once it holds
hidio.scheduler_warmup of them).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import optax

from hidio_jax import features as feats
from hidio_jax import replay as rb
from hidio_jax.discriminator import Discriminator, discriminator_loss, intrinsic_reward
from hidio_jax.networks import WorkerTorso, target_entropy
from hidio_jax.sac import SAC, Batch, SACState, update_if


@flax.struct.dataclass
class HIDIOState:
    scheduler: SACState
    worker: SACState
    disc_params: Any
    disc_opt: Any


@flax.struct.dataclass
class OptionCarry:
    option: jax.Array  # [N, D]
    k: jax.Array  # [N] int32: the step index of the next act in its option; 0 starts a new option
    states: jax.Array  # [N, K, obs] newest first: the states of this option acted on so far
    actions: jax.Array  # [N, K, act] newest first: the actions taken in this option
    start_obs: jax.Array  # [N, obs] s_{h,0}
    ret: jax.Array  # [N] R_h so far: sum_k gamma^k r


@flax.struct.dataclass
class HIDIOReplay:
    steps: rb.Replay
    options: rb.EnvRing


@dataclasses.dataclass(frozen=True)
class HIDIOAgent:
    scheduler: SAC
    worker: SAC
    disc: Discriminator
    obs_size: int
    action_size: int
    option_length: int
    option_dim: int
    feature: str
    shortsighted: str
    gamma: float
    batch_size: int
    disc_learning_rate: float
    scheduler_warmup: int
    uniform_options: bool = False

    @classmethod
    def from_config(cls, cfg, obs_size: int, action_size: int) -> HIDIOAgent:
        h, s = cfg.hidio, cfg.sac
        scheduler = SAC.from_config(s, h.option_dim)
        scheduler = dataclasses.replace(
            scheduler, target_entropy=target_entropy(h.option_dim, h.scheduler_target_entropy_delta))
        worker = dataclasses.replace(
            SAC.from_config(s, action_size), hidden=tuple(h.worker_hidden), fixed_alpha=h.worker_alpha,
            make_torso=functools.partial(WorkerTorso, h.worker_embed, h.option_length))
        return cls(scheduler, worker, Discriminator(tuple(h.discriminator_hidden), h.option_dim), obs_size,
                   action_size, h.option_length, h.option_dim, h.feature, h.shortsighted, s.gamma, s.batch_size,
                   s.learning_rate, h.scheduler_warmup, h.uniform_options)

    # --- shapes -------------------------------------------------------------------------------------------------
    @property
    def disc_optimizer(self):
        return optax.adam(self.disc_learning_rate)

    def worker_input(self, states, actions, k, option) -> dict:
        return {"states": states, "actions": actions, "steps_left": self.option_length - 1 - k, "option": option}

    def init(self, key: jax.Array) -> HIDIOState:
        ks, kw, kd = jax.random.split(key, 3)
        K, D = self.option_length, self.option_dim
        sched = self.scheduler.init(ks, jnp.zeros((1, self.obs_size)), jnp.zeros((1, D)))
        inp = self.worker_input(jnp.zeros((1, K, self.obs_size)), jnp.zeros((1, K, self.action_size)),
                                jnp.zeros((1,), jnp.int32), jnp.zeros((1, D)))
        worker = self.worker.init(kw, inp, jnp.zeros((1, self.action_size)))
        x = jnp.zeros((1, feats.feature_size(self.feature, self.obs_size, self.action_size, K)))
        disc_params = self.disc.init(kd, x)
        return HIDIOState(sched, worker, disc_params, self.disc_optimizer.init(disc_params))

    def init_carry(self, num_envs: int) -> OptionCarry:
        K = self.option_length
        z = jnp.zeros
        return OptionCarry(z((num_envs, self.option_dim)), z(num_envs, jnp.int32), z((num_envs, K, self.obs_size)),
                           z((num_envs, K, self.action_size)), z((num_envs, self.obs_size)), z(num_envs))

    # --- acting -------------------------------------------------------------------------------------------------
    def act(self, state: HIDIOState, carry: OptionCarry, obs, key, random, deterministic: bool = False,
            option=None):
        """`option` [N, D], if given, replaces the scheduler's choice at every option start (held options)."""
        k_s, k_w, k_ru, k_ra = jax.random.split(key, 4)
        new = carry.k == 0

        def pick(_):
            if option is not None:
                return jnp.where(new[:, None], option, carry.option)
            u = self.scheduler.act(state.scheduler.actor_params, obs, k_s, deterministic)
            if not deterministic:
                explore = jnp.logical_or(random, self.uniform_options)
                u = jnp.where(explore, jax.random.uniform(k_ru, u.shape, minval=-1.0, maxval=1.0), u)
            return jnp.where(new[:, None], u, carry.option)

        # The scheduler runs only on steps where some env starts an option (1 in K for fixed-length episodes).
        u = jax.lax.cond(jnp.any(new), pick, lambda _: carry.option, None)
        prev_states = jnp.where(new[:, None, None], 0.0, carry.states)
        prev_actions = jnp.where(new[:, None, None], 0.0, carry.actions)
        states = jnp.concatenate([obs[:, None], prev_states[:, :-1]], axis=1)
        inp = self.worker_input(states, prev_actions, carry.k, u)
        action = self.worker.act(state.worker.actor_params, inp, k_w, deterministic)
        if not deterministic:
            action = jnp.where(random, jax.random.uniform(k_ra, action.shape, minval=-1.0, maxval=1.0), action)
        carry = carry.replace(option=u, states=states, actions=prev_actions,
                              start_obs=jnp.where(new[:, None], obs, carry.start_obs),
                              ret=jnp.where(new, 0.0, carry.ret))
        return action, carry

    def observe(self, carry: OptionCarry, obs, action, nxt):
        k = carry.k
        term = nxt.info["termination"]
        final_obs = nxt.info["final_obs"]
        ret = carry.ret + jnp.power(self.gamma, k.astype(jnp.float32)) * nxt.reward
        option_end = (k == self.option_length - 1) | (nxt.done > 0)
        record = {
            "obs": obs, "action": action, "next_obs": final_obs, "termination": term, "k": k,
            "option": carry.option, "option_end": option_end.astype(jnp.float32),
            "sched": {"obs": carry.start_obs, "option": carry.option, "reward": ret,
                      "discount": jnp.power(self.gamma, (k + 1).astype(jnp.float32)) * (1.0 - term),
                      "next_obs": final_obs},
        }
        actions = jnp.concatenate([action[:, None], carry.actions[:, :-1]], axis=1)
        carry = carry.replace(k=jnp.where(option_end, 0, k + 1), actions=actions, ret=ret)
        return carry, record

    def step_stats(self, record) -> dict:
        return {"option_switches": jnp.sum(record["option_end"])}

    # --- replay -------------------------------------------------------------------------------------------------
    def init_replay(self, record, rows: int) -> HIDIOReplay:
        steps = {k: v for k, v in record.items() if k != "sched"}
        return HIDIOReplay(rb.init(steps, rows), rb.init_env_ring(record["sched"], -(-rows // self.option_length)))

    def insert(self, replay: HIDIOReplay, records) -> HIDIOReplay:
        steps = {k: v for k, v in records.items() if k != "sched"}
        return HIDIOReplay(rb.insert(replay.steps, steps),
                           rb.insert_masked(replay.options, records["sched"], records["option_end"]))

    def can_train(self, replay: HIDIOReplay):
        return (replay.steps.size >= self.option_length) & (jnp.sum(replay.options.size) >= 1)

    # --- learning -----------------------------------------------------------------------------------------------
    def worker_batch(self, window, next_option):
        """From windows of K steps ending at the sampled step t (oldest first): the worker's input at t and at
        t + 1, the action, the shortsighted discount, and the discriminator's sub-trajectory for the reward."""
        K = self.option_length
        j = jnp.arange(K)
        k = window["k"][:, -1]
        option = window["option"][:, -1]
        obs_new_first = window["obs"][:, ::-1]  # j: s_{k-j}
        act_new_first = window["action"][:, ::-1]  # j: a_{k-j}
        next_obs = window["next_obs"][:, -1]
        seen = (j[None] <= k[:, None])[..., None]
        states = jnp.where(seen, obs_new_first, 0.0)
        prev_actions = jnp.where((j[None] <= k[:, None] - 1)[..., None],
                                 jnp.concatenate([act_new_first[:, 1:], jnp.zeros_like(act_new_first[:, :1])], 1), 0.0)
        inp = self.worker_input(states, prev_actions, k, option)

        boundary = k == K - 1
        first = jnp.concatenate([next_obs[:, None], jnp.zeros_like(states[:, 1:])], axis=1)
        same = jnp.concatenate([next_obs[:, None], states[:, :-1]], axis=1)
        b3 = boundary[:, None, None]
        nxt = {"states": jnp.where(b3, first, same),
               "actions": jnp.where(b3, 0.0, jnp.where(seen, act_new_first, 0.0)),
               "steps_left": jnp.where(boundary, K - 1, K - 2 - k),
               "option": jnp.where(boundary[:, None], next_option, option)}

        term = window["termination"][:, -1]
        if self.shortsighted == "hard":
            discount = jnp.where(boundary, 0.0, 1.0) * (1.0 - term)
        else:
            discount = (1.0 - 1.0 / K) * (1.0 - term)

        # The sub-trajectory, oldest first: s_0 .. s_k from the window, s_{k+1} = next_obs, zeros after.
        i = jnp.arange(K + 1)
        src = jnp.clip(K - 1 - k[:, None] + i[None], 0, K - 1)  # window position of s_i (i <= k)
        past = jnp.take_along_axis(window["obs"], src[..., None], axis=1)
        sub_states = jnp.where((i[None] <= k[:, None])[..., None], past,
                               jnp.where((i[None] == k[:, None] + 1)[..., None], next_obs[:, None], 0.0))
        acts = jnp.take_along_axis(window["action"], src[:, :K, None], axis=1)
        sub_actions = jnp.where((j[None] <= k[:, None])[..., None], acts, 0.0)
        sub = feats.SubTrajectory(sub_states, sub_actions, k)
        return inp, nxt, discount, sub, option

    def update(self, state: HIDIOState, replay: HIDIOReplay, key: jax.Array):
        k_w, k_s, k_next, k_wu, k_su = jax.random.split(key, 5)
        window = rb.sample_windows(replay.steps, k_w, self.batch_size, self.option_length)
        next_obs = window["next_obs"][:, -1]
        next_option, _ = self.scheduler.sample(state.scheduler.actor_params, next_obs, k_next)
        inp, nxt, discount, sub, option = self.worker_batch(window, next_option)

        x = feats.feature(self.feature, sub)

        def d_loss(p):
            pred = self.disc.apply(p, x)
            return discriminator_loss(pred, option), pred

        (dl, pred), grad = jax.value_and_grad(d_loss, has_aux=True)(state.disc_params)
        # Rewards from the discriminator's current parameters (the ones before this step's update).
        reward = intrinsic_reward(jax.lax.stop_gradient(pred), option)
        upd, disc_opt = self.disc_optimizer.update(grad, state.disc_opt, state.disc_params)
        disc_params = optax.apply_updates(state.disc_params, upd)

        worker, wm = self.worker.update(
            state.worker, Batch(inp, window["action"][:, -1], reward, discount, nxt), k_wu)

        sb = rb.sample_env_ring(replay.options, k_s, self.batch_size)
        sched_batch = Batch(sb["obs"], sb["option"], sb["reward"], sb["discount"], sb["next_obs"])

        def sched_update(s):
            return self.scheduler.update(s, sched_batch, k_su)

        ready = jnp.sum(replay.options.size) >= self.scheduler_warmup
        scheduler, sm = update_if(ready, sched_update, state.scheduler)

        metrics = {"disc_loss": dl, "intrinsic_reward": jnp.mean(reward),
                   **{f"worker_{k}": v for k, v in wm.items() if k not in ("alpha_loss",)},
                   **{f"scheduler_{k}": v for k, v in sm.items()}}
        return HIDIOState(scheduler, worker, disc_params, disc_opt), metrics

    def policy_params(self, state: HIDIOState):
        return {"scheduler": state.scheduler.actor_params, "worker": state.worker.actor_params}

    def with_policy(self, state: HIDIOState, policy) -> HIDIOState:
        return state.replace(scheduler=state.scheduler.replace(actor_params=policy["scheduler"]),
                             worker=state.worker.replace(actor_params=policy["worker"]))
