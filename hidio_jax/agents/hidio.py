"""HIDIO (docs/algorithm.md): a scheduler SAC over options u in [-1, 1]^D every K steps, a worker SAC on the intrinsic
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

Pre-training (the paper's baseline of section 4.3, hidio.pretrain_steps > 0): a `PretrainClock` in the state,
set from the run's env steps at every iteration (`with_env_steps`), first has the options drawn uniformly and the
scheduler wait, then holds the worker, the discriminator and the observation statistics fixed while the scheduler
learns. The switch is a value, not a branch: one program for both phases, and for runs that switch at different
steps.

Shapes and values: K, the feature and hard/soft are `OptionHypers` in the state, values rather than shapes, so
that runs which differ in them share one compiled program (hidio_jax/batched.py, the sweep). The agent's static
`max_option_length` and `features` fix the shapes: option slots beyond K stay zero, and each feature is zero
padded to the longest. A run initialises at its own shapes and is zero padded into these (`init`), so that a
padded run starts, and stays, the run it would be alone: padded inputs are zero, their weights get zero
gradients and Adam leaves them at zero.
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
from hidio_jax import normalizer
from hidio_jax import replay as rb
from hidio_jax.discriminator import Discriminator, discriminator_loss, intrinsic_reward
from hidio_jax.networks import WorkerTorso, target_entropy
from hidio_jax.parallel import pmean, psum
from hidio_jax.sac import SAC, Batch, SACState, keep_if, update_if

# The step records that learning reads only at a window's last step (worker_batch): gathered for that row alone,
# not W times.
WINDOW_END_ONLY = ("next_obs", "termination", "k", "option", "option_end")


@flax.struct.dataclass
class OptionHypers:
    option_length: jax.Array  # int32 K, <= the agent's max_option_length
    feature: jax.Array  # int32 index into the agent's `features`
    soft: jax.Array  # bool: shortsighted soft (eta = 1 - 1/K at every step) rather than hard


@flax.struct.dataclass
class PretrainClock:
    until: jax.Array  # int32: env steps of pre-training; 0: joint training throughout
    env_steps: jax.Array  # int32: env steps the run had collected when this iteration began

    @property
    def pretraining(self) -> jax.Array:
        """Options uniform, the scheduler waiting."""
        return self.env_steps < self.until

    @property
    def frozen(self) -> jax.Array:
        """Past pre-training: the worker, the discriminator and the observation statistics held fixed."""
        return (self.until > 0) & (self.env_steps >= self.until)


@flax.struct.dataclass
class HIDIOState:
    scheduler: SACState
    worker: SACState
    disc_params: Any
    disc_opt: Any
    hypers: OptionHypers
    obs_norm: Any = None  # normalizer.ObsStats, read by all three networks; None: off (sac.normalize_observations)
    pretrain: Any = None  # PretrainClock where the run's family pre-trains (hidio.pretrain_steps); None: never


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
    uniform_options: bool
    worker_embed: int
    # The shapes (see the module doc): option slots for K up to max_option_length, the option ring sized for K
    # down to min_option_length, discriminator inputs for each of `features`. 0 / (): this run's own.
    max_option_length: int = 0
    min_option_length: int = 0
    features: tuple[str, ...] = ()
    axis_name: str | None = None  # data parallel (hidio_jax/parallel.py); see with_devices
    normalize_observations: bool = False
    pretrain_steps: int = 0  # this run's hidio.pretrain_steps (a value in its state: see with_run)
    pretrain_clock: bool = False  # the state carries a PretrainClock: some run of the family pre-trains

    @classmethod
    def from_config(cls, cfg, obs_size: int, action_size: int) -> HIDIOAgent:
        h, s = cfg.hidio, cfg.sac
        scheduler = dataclasses.replace(SAC.from_config(s, h.option_dim),
                                        target_entropy=target_entropy(h.option_dim, h.scheduler_target_entropy_delta))
        worker = dataclasses.replace(SAC.from_config(s, action_size), hidden=tuple(h.worker_hidden),
                                     fixed_alpha=h.worker_alpha)
        agent = cls(scheduler, worker, Discriminator(tuple(h.discriminator_hidden), h.option_dim), obs_size,
                    action_size, h.option_length, h.option_dim, h.feature, h.shortsighted, s.gamma, s.batch_size,
                    s.learning_rate, h.scheduler_warmup, h.uniform_options, h.worker_embed,
                    normalize_observations=s.normalize_observations, pretrain_steps=h.pretrain_steps,
                    pretrain_clock=h.pretrain_steps > 0)
        return agent.with_shapes()

    def with_shapes(self, max_option_length: int = 0, min_option_length: int = 0,
                    features: tuple[str, ...] = ()) -> HIDIOAgent:
        """This agent with the shapes of a family of runs (K in [min, max], the feature among `features`)."""
        hi = max_option_length or self.option_length
        lo = min_option_length or self.option_length
        names = tuple(features) or (self.feature,)
        if not lo <= self.option_length <= hi:
            raise ValueError(f"option_length {self.option_length} outside the shapes' range [{lo}, {hi}]")
        if self.feature not in names:
            raise ValueError(f"feature {self.feature!r} is not among the shapes' features {list(names)}")
        worker = dataclasses.replace(self.worker, make_torso=functools.partial(WorkerTorso, self.worker_embed, hi))
        return dataclasses.replace(self, worker=worker, max_option_length=hi, min_option_length=lo, features=names)

    def with_devices(self, axis: str, devices: int) -> HIDIOAgent:
        """This agent as one of `devices` data-parallel replicas: its share of each batch, gradients averaged
        (scheduler, worker and discriminator), counts of the option ring summed over the devices."""
        return dataclasses.replace(self, batch_size=self.batch_size // devices, axis_name=axis,
                                   scheduler=dataclasses.replace(self.scheduler, axis_name=axis),
                                   worker=dataclasses.replace(self.worker, axis_name=axis))

    def with_run(self, option_length: int, feature: str, shortsighted: str, pretrain_steps: int = 0) -> HIDIOAgent:
        """The same shapes, initialising (`init`, `init_replay`) the run with these option settings."""
        return dataclasses.replace(self, option_length=option_length, feature=feature, shortsighted=shortsighted,
                                   pretrain_steps=pretrain_steps).with_shapes(
            self.max_option_length, self.min_option_length, self.features)

    # --- shapes -------------------------------------------------------------------------------------------------
    @property
    def disc_optimizer(self):
        return optax.adam(self.disc_learning_rate)

    @property
    def disc_input_size(self) -> int:
        return max(feats.feature_size(f, self.obs_size, self.action_size, self.max_option_length)
                   for f in self.features)

    def disc_input(self, hypers: OptionHypers, sub: feats.SubTrajectory) -> jax.Array:
        """The discriminator's input: the run's feature, zero padded to `disc_input_size`."""
        n = self.disc_input_size

        def padded(name):
            return lambda s: _pad_last(feats.feature(name, s), n)

        if len(self.features) == 1:
            return padded(self.features[0])(sub)
        return jax.lax.switch(hypers.feature, [padded(f) for f in self.features], sub)

    def recognise(self, state: HIDIOState, sub: feats.SubTrajectory) -> jax.Array:
        """The discriminator's estimate of the option [B, D] behind raw sub-trajectories (evaluation, option
        checks): their states normalised as learning reads them, the slots past s_{k+1} left zero."""
        if state.obs_norm is not None:
            filled = (jnp.arange(sub.states.shape[1])[None] <= sub.k[:, None] + 1)[..., None]
            sub = sub.replace(states=jnp.where(filled, normalizer.normalize(state.obs_norm, sub.states), 0.0))
        return self.disc.apply(state.disc_params, self.disc_input(state.hypers, sub))

    def worker_input(self, states, actions, k, option, option_length) -> dict:
        return {"states": states, "actions": actions, "steps_left": option_length - 1 - k, "option": option}

    def hypers(self) -> OptionHypers:
        return OptionHypers(jnp.asarray(self.option_length, jnp.int32),
                            jnp.asarray(self.features.index(self.feature), jnp.int32),
                            jnp.asarray(self.shortsighted == "soft"))

    def _init_params(self, key: jax.Array) -> tuple:
        ks, kw, kd = jax.random.split(key, 3)
        K, D = self.max_option_length, self.option_dim
        sched = self.scheduler.init(ks, jnp.zeros((1, self.obs_size)), jnp.zeros((1, D)))
        inp = self.worker_input(jnp.zeros((1, K, self.obs_size)), jnp.zeros((1, K, self.action_size)),
                                jnp.zeros((1,), jnp.int32), jnp.zeros((1, D)), K)
        worker = self.worker.init(kw, inp, jnp.zeros((1, self.action_size)))
        disc_params = self.disc.init(kd, jnp.zeros((1, self.disc_input_size)))
        return sched, worker, disc_params, self.disc_optimizer.init(disc_params)

    def init(self, key: jax.Array) -> HIDIOState:
        """Parameters drawn at this run's own shapes (K slots, its one feature), zero padded to the agent's."""
        own = dataclasses.replace(self, features=()).with_shapes()
        params = own._init_params(key)
        if (own.max_option_length, own.features) != (self.max_option_length, self.features):
            params = jax.tree_util.tree_map(_pad_to, params, jax.eval_shape(self._init_params, key))
        obs_norm = normalizer.init(self.obs_size) if self.normalize_observations else None
        clock = None
        if self.pretrain_clock:
            clock = PretrainClock(jnp.asarray(self.pretrain_steps, jnp.int32), jnp.zeros((), jnp.int32))
        return HIDIOState(*params, self.hypers(), obs_norm, clock)

    def with_env_steps(self, state: HIDIOState, env_steps) -> HIDIOState:
        """The state as of an iteration that begins at `env_steps`: the pre-training clock set (a no-op without)."""
        if state.pretrain is None:
            return state
        return state.replace(pretrain=state.pretrain.replace(env_steps=jnp.asarray(env_steps, jnp.int32)))

    def init_carry(self, num_envs: int) -> OptionCarry:
        K = self.max_option_length
        z = jnp.zeros
        return OptionCarry(z((num_envs, self.option_dim)), z(num_envs, jnp.int32), z((num_envs, K, self.obs_size)),
                           z((num_envs, K, self.action_size)), z((num_envs, self.obs_size)), z(num_envs))

    # --- acting -------------------------------------------------------------------------------------------------
    def act(self, state: HIDIOState, carry: OptionCarry, obs, key, random, deterministic: bool = False,
            option=None):
        """`option` [N, D], if given, replaces the scheduler's choice at every option start (held options)."""
        k_s, k_w, k_ru, k_ra = jax.random.split(key, 4)
        new = carry.k == 0
        # The carry's states feed the worker alone, normalised when acted on (at most K - 1 steps of statistics
        # old); s_{h,0} goes to the replay, raw.
        raw, obs = obs, normalizer.normalize(state.obs_norm, obs)

        # The scheduler acts at every step and is kept only where an option starts: skipping it under lax.cond on
        # the other K - 1 steps would cost a host sync per step on a GPU (see sac.update_if).
        if option is not None:
            u = option
        else:
            u = self.scheduler.act(state.scheduler.actor_params, obs, k_s, deterministic)
            if not deterministic:
                explore = jnp.logical_or(random, self.uniform_options)
                if state.pretrain is not None:
                    explore = jnp.logical_or(explore, state.pretrain.pretraining)
                u = jnp.where(explore, jax.random.uniform(k_ru, u.shape, minval=-1.0, maxval=1.0), u)
        u = jnp.where(new[:, None], u, carry.option)
        prev_states = jnp.where(new[:, None, None], 0.0, carry.states)
        prev_actions = jnp.where(new[:, None, None], 0.0, carry.actions)
        states = jnp.concatenate([obs[:, None], prev_states[:, :-1]], axis=1)
        inp = self.worker_input(states, prev_actions, carry.k, u, state.hypers.option_length)
        action = self.worker.act(state.worker.actor_params, inp, k_w, deterministic)
        if not deterministic:
            action = jnp.where(random, jax.random.uniform(k_ra, action.shape, minval=-1.0, maxval=1.0), action)
        carry = carry.replace(option=u, states=states, actions=prev_actions,
                              start_obs=jnp.where(new[:, None], raw, carry.start_obs),
                              ret=jnp.where(new, 0.0, carry.ret))
        return action, carry

    def observe(self, state: HIDIOState, carry: OptionCarry, obs, action, nxt):
        k = carry.k
        term = nxt.info["termination"]
        final_obs = nxt.info["final_obs"]
        ret = carry.ret + jnp.power(self.gamma, k.astype(jnp.float32)) * nxt.reward
        option_end = (k == state.hypers.option_length - 1) | (nxt.done > 0)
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

    def update_obs_stats(self, state: HIDIOState, records) -> HIDIOState:
        """The observation statistics with a rollout's records [T, N, ...] added (a no-op with them off, and once
        pre-training is over: the fixed worker and discriminator keep reading what they learnt on)."""
        stats = normalizer.update(state.obs_norm, records["obs"], self.axis_name)
        if state.pretrain is not None and stats is not None:
            stats = keep_if(state.pretrain.frozen, state.obs_norm, stats)
        return state.replace(obs_norm=stats)

    # --- replay -------------------------------------------------------------------------------------------------
    def init_replay(self, record, rows: int) -> HIDIOReplay:
        """The option ring holds ceil(rows / K) option transitions per env (as many options as the step buffer
        holds steps), in a buffer sized for the shortest K of the shapes."""
        steps = {k: v for k, v in record.items() if k != "sched"}
        ring = rb.init_env_ring(record["sched"], -(-rows // self.min_option_length), -(-rows // self.option_length))
        return HIDIOReplay(rb.init(steps, rows, end_only=WINDOW_END_ONLY), ring)

    def insert(self, replay: HIDIOReplay, records) -> HIDIOReplay:
        steps = {k: v for k, v in records.items() if k != "sched"}
        return HIDIOReplay(rb.insert(replay.steps, steps),
                           rb.insert_masked(replay.options, records["sched"], records["option_end"]))

    def options_held(self, replay: HIDIOReplay):
        return psum(jnp.sum(replay.options.size), self.axis_name)

    def can_train(self, replay: HIDIOReplay):
        return (replay.steps.size >= self.max_option_length) & (self.options_held(replay) >= 1)

    # --- learning -----------------------------------------------------------------------------------------------
    def worker_batch(self, window, next_option, hypers: OptionHypers):
        """From windows of W = max_option_length steps ending at the sampled step t (oldest first; only the last
        k + 1 belong to the option): the worker's input at t and at t + 1, the action, the shortsighted
        discount, and the discriminator's sub-trajectory for the reward (W slots, zeros after s_{k+1}).
        Of the WINDOW_END_ONLY entries only the last row is read: W rows or just that one."""
        K, W = hypers.option_length, self.max_option_length
        j = jnp.arange(W)
        k = window["k"][:, -1]
        option = window["option"][:, -1]
        obs_new_first = window["obs"][:, ::-1]  # j: s_{k-j}
        act_new_first = window["action"][:, ::-1]  # j: a_{k-j}
        next_obs = window["next_obs"][:, -1]
        seen = (j[None] <= k[:, None])[..., None]
        states = jnp.where(seen, obs_new_first, 0.0)
        prev_actions = jnp.where((j[None] <= k[:, None] - 1)[..., None],
                                 jnp.concatenate([act_new_first[:, 1:], jnp.zeros_like(act_new_first[:, :1])], 1), 0.0)
        inp = self.worker_input(states, prev_actions, k, option, K)

        boundary = k == K - 1
        first = jnp.concatenate([next_obs[:, None], jnp.zeros_like(states[:, 1:])], axis=1)
        same = jnp.concatenate([next_obs[:, None], states[:, :-1]], axis=1)
        b3 = boundary[:, None, None]
        nxt = {"states": jnp.where(b3, first, same),
               "actions": jnp.where(b3, 0.0, jnp.where(seen, act_new_first, 0.0)),
               "steps_left": jnp.where(boundary, K - 1, K - 2 - k),
               "option": jnp.where(boundary[:, None], next_option, option)}

        term = window["termination"][:, -1]
        soft = (1.0 - 1.0 / K.astype(jnp.float32)) * (1.0 - term)
        discount = jnp.where(hypers.soft, soft, jnp.where(boundary, 0.0, 1.0) * (1.0 - term))

        # The sub-trajectory, oldest first: s_0 .. s_k from the window, s_{k+1} = next_obs, zeros after.
        i = jnp.arange(W + 1)
        src = jnp.clip(W - 1 - k[:, None] + i[None], 0, W - 1)  # window position of s_i (i <= k)
        past = jnp.take_along_axis(window["obs"], src[..., None], axis=1)
        sub_states = jnp.where((i[None] <= k[:, None])[..., None], past,
                               jnp.where((i[None] == k[:, None] + 1)[..., None], next_obs[:, None], 0.0))
        acts = jnp.take_along_axis(window["action"], src[:, :W, None], axis=1)
        sub_actions = jnp.where((j[None] <= k[:, None])[..., None], acts, 0.0)
        sub = feats.SubTrajectory(sub_states, sub_actions, k)
        return inp, nxt, discount, sub, option

    def sample(self, state: HIDIOState, replay: HIDIOReplay, key: jax.Array) -> dict:
        """The replay gathers of one update (the loop may draw an iteration's at once: loop.presample): windows of
        W rows of the step buffer, their end drawn as if they were K long (a window needs only its option's k + 1),
        a batch of option transitions, and whether the scheduler has its warm-up of them."""
        k_w, k_s = jax.random.split(key)
        window = rb.sample_windows(replay.steps, k_w, self.batch_size, self.max_option_length,
                                   state.hypers.option_length)
        return {"window": window, "options": rb.sample_env_ring(replay.options, k_s, self.batch_size),
                "scheduler_ready": self.options_held(replay) >= self.scheduler_warmup}

    def update(self, state: HIDIOState, replay: HIDIOReplay, key: jax.Array):
        k_sample, k_learn = jax.random.split(key)
        return self.learn(state, self.sample(state, replay, k_sample), k_learn)

    def learn(self, state: HIDIOState, sample: dict, key: jax.Array):
        k_next, k_wu, k_su = jax.random.split(key, 3)
        hypers = state.hypers
        # The replay holds raw observations: read here at the statistics of the moment.
        window = normalizer.normalize_transitions(state.obs_norm, sample["window"])
        sb = normalizer.normalize_transitions(state.obs_norm, sample["options"])
        sched_batch = Batch(sb["obs"], sb["option"], sb["reward"], sb["discount"], sb["next_obs"])
        ready = sample["scheduler_ready"]
        if state.pretrain is not None:
            ready = ready & ~state.pretrain.pretraining
        scheduler, sm = update_if(ready, lambda st: self.scheduler.update(st, sched_batch, k_su), state.scheduler)

        next_obs = window["next_obs"][:, -1]
        next_option, _ = self.scheduler.sample(state.scheduler.actor_params, next_obs, k_next)
        inp, nxt, discount, sub, option = self.worker_batch(window, next_option, hypers)

        x = self.disc_input(hypers, sub)

        def d_loss(p):
            pred = self.disc.apply(p, x)
            return discriminator_loss(pred, option), pred

        (dl, pred), grad = jax.value_and_grad(d_loss, has_aux=True)(state.disc_params)
        grad = pmean(grad, self.axis_name)
        # Rewards from the discriminator's current parameters (the ones before this step's update).
        reward = intrinsic_reward(jax.lax.stop_gradient(pred), option)
        upd, disc_opt = self.disc_optimizer.update(grad, state.disc_opt, state.disc_params)
        disc_params = optax.apply_updates(state.disc_params, upd)

        worker, wm = self.worker.update(
            state.worker, Batch(inp, window["action"][:, -1], reward, discount, nxt), k_wu)
        if state.pretrain is not None:  # computed, and reported, but not applied once fixed
            old = (state.worker, state.disc_params, state.disc_opt)
            worker, disc_params, disc_opt = keep_if(state.pretrain.frozen, old, (worker, disc_params, disc_opt))

        metrics = {"disc_loss": dl, "intrinsic_reward": jnp.mean(reward),
                   **{f"worker_{k}": v for k, v in wm.items() if k not in ("alpha_loss",)},
                   **{f"scheduler_{k}": v for k, v in sm.items()}}
        return state.replace(scheduler=scheduler, worker=worker, disc_params=disc_params, disc_opt=disc_opt), metrics

    def policy_params(self, state: HIDIOState):
        """What acting needs: both actors, and the observation statistics where they are on."""
        return {"scheduler": state.scheduler.actor_params, "worker": state.worker.actor_params,
                **normalizer.in_policy(state.obs_norm)}

    def with_policy(self, state: HIDIOState, policy) -> HIDIOState:
        return state.replace(scheduler=state.scheduler.replace(actor_params=policy["scheduler"]),
                             worker=state.worker.replace(actor_params=policy["worker"]),
                             obs_norm=policy.get("obs_norm", state.obs_norm))


def _pad_last(x: jax.Array, n: int) -> jax.Array:
    return jnp.pad(x, [(0, 0)] * (x.ndim - 1) + [(0, n - x.shape[-1])])


def _pad_to(x, like):
    """x zero padded at the end of each axis to the shape of `like`."""
    if x.shape == like.shape:
        return x
    return jnp.pad(x, [(0, b - a) for a, b in zip(x.shape, like.shape, strict=True)])
