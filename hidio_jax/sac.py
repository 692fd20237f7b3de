"""Soft actor-critic as small pure losses and one update over typed state.

The losses work on arrays (rlax style) and are tested against hand computations; `SAC.update` composes them
with the networks. A `Batch` carries `discount`, the full bootstrap factor of each transition (gamma, gamma^K
for the scheduler, 0 on termination, HIDIO's shortsighted masks), so the one update serves every learner here.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp
import optax

from hidio_jax.networks import (
    TanhGaussianActor,
    TwinCritic,
    tanh_gaussian_from_noise,
    tanh_gaussian_sample,
    target_entropy,
)
from hidio_jax.parallel import pmean


# --- losses ---------------------------------------------------------------------------------------------------
def soft_td_target(reward, discount, next_q, next_log_prob, alpha):
    """r + discount * (min_i Q_target_i(s', a') - alpha * log pi(a'|s')); next_q is [2, B]."""
    return reward + discount * (jnp.min(next_q, axis=0) - alpha * next_log_prob)


def critic_loss(q, target):
    """0.5 * sum over the twin critics of the mean squared TD error; q is [2, B]. The target is not differentiated."""
    return 0.5 * jnp.sum(jnp.mean(jnp.square(q - jax.lax.stop_gradient(target)[None]), axis=-1))


def actor_loss(q, log_prob, alpha):
    """mean(alpha * log pi(a|s) - min_i Q_i(s, a)); q is [2, B]."""
    return jnp.mean(alpha * log_prob - jnp.min(q, axis=0))


def alpha_loss(log_alpha, log_prob, target_ent):
    """-log_alpha * (log pi + target entropy): raises alpha when the policy's entropy is below the target."""
    return -jnp.mean(log_alpha * jax.lax.stop_gradient(log_prob + target_ent))


def update_if(pred, update, state):
    """`update(state) -> (state, metrics)` where pred holds, else (state, zero metrics).

    The update is computed either way and selected, not skipped under lax.cond: on a GPU, XLA's conditional copies
    its predicate to the host and blocks until the stream drains (a host sync per call, inside the scanned chunk),
    while the work it would save is only the warm-up's few iterations."""
    new, metrics = update(state)
    return (keep_if(pred, new, state),
            jax.tree_util.tree_map(lambda m: jnp.where(pred, m, jnp.zeros_like(m)), metrics))


def keep_if(pred, a, b):
    """`a` where pred holds, else `b`, leaf by leaf (a select, not a branch: see update_if)."""
    return jax.tree_util.tree_map(lambda x, y: jnp.where(pred, x, y), a, b)


def polyak(target, online, tau):
    return jax.tree_util.tree_map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


# --- state and update -----------------------------------------------------------------------------------------
@flax.struct.dataclass
class Batch:
    obs: Any
    action: jax.Array
    reward: jax.Array
    discount: jax.Array
    next_obs: Any


@flax.struct.dataclass
class SACState:
    actor_params: Any
    critic_params: Any
    target_critic_params: Any
    log_alpha: jax.Array
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    steps: jax.Array  # updates done
    # The flat SAC agent's observation statistics (hidio_jax/normalizer.py; None: off). The learner carries them
    # through its update and neither reads nor changes them: the agent normalises its batches (agents/sac.py).
    obs_norm: Any = None


@dataclasses.dataclass(frozen=True)
class SAC:
    """One SAC learner's static parts (networks, optimiser, constants); its state is a `SACState` pytree.

    `hidden`, `learning_rate`, ... come from a `SACConfig`; `make_torso` (optional) encodes structured inputs.
    """

    action_dim: int
    hidden: tuple[int, ...]
    learning_rate: float
    tau: float
    target_update_period: int
    target_entropy: float
    fixed_alpha: float | None = None
    init_log_alpha: float = 0.0
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    critic_hidden: tuple[int, ...] | None = None
    make_torso: Any = None
    axis_name: str | None = None  # data parallel: gradients are averaged over this mesh axis (hidio_jax/parallel.py)

    @classmethod
    def from_config(cls, cfg, action_dim: int, **kw) -> SAC:
        return cls(action_dim=action_dim, hidden=tuple(cfg.hidden), learning_rate=cfg.learning_rate, tau=cfg.tau,
                   target_update_period=cfg.target_update_period,
                   target_entropy=target_entropy(action_dim, cfg.target_entropy_delta), fixed_alpha=cfg.fixed_alpha,
                   init_log_alpha=cfg.init_log_alpha, log_std_min=cfg.log_std_min, log_std_max=cfg.log_std_max, **kw)

    @property
    def actor(self) -> nn.Module:
        return TanhGaussianActor(self.hidden, self.action_dim, self.log_std_min, self.log_std_max, self.make_torso)

    @property
    def critic(self) -> nn.Module:
        return TwinCritic(self.critic_hidden or self.hidden, self.make_torso)

    @property
    def optimizer(self) -> optax.GradientTransformation:
        return optax.adam(self.learning_rate)

    def init(self, key: jax.Array, obs_example, action_example: jax.Array) -> SACState:
        ka, kc = jax.random.split(key)
        actor_params = self.actor.init(ka, obs_example)
        critic_params = self.critic.init(kc, obs_example, action_example)
        log_alpha = jnp.asarray(self.init_log_alpha, jnp.float32)
        opt = self.optimizer
        return SACState(actor_params, critic_params, critic_params, log_alpha, opt.init(actor_params),
                        opt.init(critic_params), opt.init(log_alpha), jnp.zeros((), jnp.int32))

    def alpha(self, state: SACState) -> jax.Array:
        if self.fixed_alpha is not None:
            return jnp.asarray(self.fixed_alpha, jnp.float32)
        return jnp.exp(state.log_alpha)

    def act(self, actor_params, obs, key: jax.Array, deterministic: bool = False) -> jax.Array:
        mean, log_std = self.actor.apply(actor_params, obs)
        if deterministic:
            return jnp.tanh(mean)
        return tanh_gaussian_sample(mean, log_std, key)[0]

    def sample(self, actor_params, obs, key):
        mean, log_std = self.actor.apply(actor_params, obs)
        return tanh_gaussian_from_noise(mean, log_std, self.noise(key, mean.shape))

    def noise(self, key: jax.Array, shape) -> jax.Array:
        """Standard normal noise for a batch of `shape`. Data parallel, it is this device's rows of the noise of
        the global batch, so that an update with a given key does not depend on how its batch is split."""
        if self.axis_name is None:
            return jax.random.normal(key, shape)
        devices = jax.lax.psum(1, self.axis_name)
        full = jax.random.normal(key, (shape[0] * devices, *shape[1:]))
        return jax.lax.dynamic_slice_in_dim(full, jax.lax.axis_index(self.axis_name) * shape[0], shape[0])

    def _grads(self, state: SACState, batch: Batch, k_next, k_pi, alpha):
        """The target from a pass of the actor and the target critic, then the critic's gradient, then the actor's
        through a third critic pass."""
        mean, log_std = self.actor.apply(state.actor_params, batch.next_obs)
        eps = self.noise(k_next, (batch.reward.shape[0], self.action_dim))
        next_a, next_logp = tanh_gaussian_from_noise(mean, log_std, eps)
        next_q = self.critic.apply(state.target_critic_params, batch.next_obs, next_a)
        target = soft_td_target(batch.reward, batch.discount, next_q, next_logp, alpha)

        def c_loss(p):
            q = self.critic.apply(p, batch.obs, batch.action)
            return critic_loss(q, target), q

        (c_val, q), c_grad = jax.value_and_grad(c_loss, has_aux=True)(state.critic_params)

        def a_loss(p):
            a, logp = self.sample(p, batch.obs, k_pi)
            return actor_loss(self.critic.apply(state.critic_params, batch.obs, a), logp, alpha), logp

        (a_val, logp), a_grad = jax.value_and_grad(a_loss, has_aux=True)(state.actor_params)
        return a_grad, c_grad, (c_val, a_val, q, logp, target)

    def update(self, state: SACState, batch: Batch, key: jax.Array) -> tuple[SACState, dict]:
        """One gradient step of critic, actor and alpha from the same state, then the target update."""
        k_next, k_pi = jax.random.split(key)
        alpha = self.alpha(state)
        opt = self.optimizer
        a_grad, c_grad, (c_val, a_val, q, logp, target) = self._grads(state, batch, k_next, k_pi, alpha)
        a_grad, c_grad = pmean((a_grad, c_grad), self.axis_name)

        c_upd, critic_opt = opt.update(c_grad, state.critic_opt, state.critic_params)
        critic_params = optax.apply_updates(state.critic_params, c_upd)
        a_upd, actor_opt = opt.update(a_grad, state.actor_opt, state.actor_params)
        actor_params = optax.apply_updates(state.actor_params, a_upd)

        if self.fixed_alpha is None:
            al_val, al_grad = jax.value_and_grad(alpha_loss)(state.log_alpha, logp, self.target_entropy)
            al_grad = pmean(al_grad, self.axis_name)
            al_upd, alpha_opt = opt.update(al_grad, state.alpha_opt, state.log_alpha)
            log_alpha = optax.apply_updates(state.log_alpha, al_upd)
        else:
            al_val, alpha_opt, log_alpha = jnp.zeros(()), state.alpha_opt, state.log_alpha

        steps = state.steps + 1
        do_target = (steps % self.target_update_period) == 0
        target_params = jax.tree_util.tree_map(
            lambda new, old: jnp.where(do_target, new, old),
            polyak(state.target_critic_params, critic_params, self.tau), state.target_critic_params)

        new = state.replace(actor_params=actor_params, critic_params=critic_params, target_critic_params=target_params,
                            log_alpha=log_alpha, actor_opt=actor_opt, critic_opt=critic_opt, alpha_opt=alpha_opt,
                            steps=steps)
        metrics = {"critic_loss": c_val, "actor_loss": a_val, "alpha_loss": al_val, "alpha": alpha,
                   "q_mean": jnp.mean(q), "entropy": -jnp.mean(logp), "target_q": jnp.mean(target)}
        return new, metrics
