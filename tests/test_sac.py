"""SAC's losses against hand computations (with and without jit), the tanh-Gaussian maths, alpha's target entropy,
the Polyak target and its update period."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hidio_jax import networks, sac


class LossTest(chex.TestCase):
    @chex.variants(with_jit=True, without_jit=True)
    def test_soft_td_target(self):
        fn = self.variant(sac.soft_td_target)
        out = fn(jnp.array([1.0, 2.0]), jnp.array([0.9, 0.0]), jnp.array([[1.0, 3.0], [2.0, 1.0]]),
                 jnp.array([0.5, 0.5]), 0.2)
        # min over critics [1, 1]; 1 + 0.9 * (1 - 0.2 * 0.5) = 1.81; discount 0 leaves the reward.
        np.testing.assert_allclose(out, [1.81, 2.0], rtol=1e-6)

    @chex.variants(with_jit=True, without_jit=True)
    def test_critic_loss(self):
        fn = self.variant(sac.critic_loss)
        # errors [[0, 1], [2, 3]]: per-critic means 0.5 and 6.5, summed 7, halved 3.5.
        np.testing.assert_allclose(fn(jnp.array([[1.0, 2.0], [3.0, 4.0]]), jnp.array([1.0, 1.0])), 3.5, rtol=1e-6)

    def test_critic_loss_does_not_differentiate_target(self):
        g = jax.grad(lambda t: sac.critic_loss(jnp.ones((2, 3)), t))(jnp.zeros(3))
        np.testing.assert_array_equal(g, 0.0)

    @chex.variants(with_jit=True, without_jit=True)
    def test_actor_loss(self):
        fn = self.variant(sac.actor_loss)
        # min q [0, 2]; alpha * logp - q = [0.5, -2.5]; mean -1.
        np.testing.assert_allclose(fn(jnp.array([[1.0, 2.0], [0.0, 5.0]]), jnp.array([1.0, -1.0]), 0.5), -1.0,
                                   rtol=1e-6)

    @chex.variants(with_jit=True, without_jit=True)
    def test_alpha_loss_value_and_direction(self):
        fn = self.variant(sac.alpha_loss)
        logp, target = jnp.array([-1.0, -3.0]), -2.0
        np.testing.assert_allclose(fn(jnp.array(0.3), logp, target), 1.2, rtol=1e-6)  # -0.3 * mean([-3, -5])
        # Entropy (2 on average) above the target (-2): the gradient step lowers alpha.
        assert float(jax.grad(fn)(jnp.array(0.3), logp, target)) > 0


def test_target_entropy_is_d_ln_0_4():
    assert networks.target_entropy(7, 0.2) == pytest.approx(7 * math.log(0.4))
    assert networks.target_entropy(4, 0.2) == pytest.approx(4 * (math.log(2.0) + math.log(0.2)))


def test_tanh_gaussian_log_prob_matches_change_of_variables():
    mean, log_std = jnp.array([[0.3, -1.2, 2.0]]), jnp.array([[-0.5, 0.1, -1.0]])
    a, logp = networks.tanh_gaussian_sample(mean, log_std, jax.random.PRNGKey(0))
    pre = jnp.arctanh(a)
    std = jnp.exp(log_std)
    direct = jnp.sum(-0.5 * ((pre - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
                     - jnp.log(1 - jnp.tanh(pre) ** 2), axis=-1)
    np.testing.assert_allclose(logp, direct, rtol=2e-3, atol=2e-3)
    assert jnp.all(jnp.abs(a) < 1)


def test_polyak():
    out = sac.polyak({"w": jnp.zeros(2)}, {"w": jnp.ones(2)}, 0.1)
    np.testing.assert_allclose(out["w"], 0.1, rtol=1e-6)


def _learner(period, fixed_alpha=None):
    return sac.SAC(action_dim=2, hidden=(8,), learning_rate=1e-2, tau=0.5, target_update_period=period,
                   target_entropy=networks.target_entropy(2, 0.2), fixed_alpha=fixed_alpha)


def _batch(key):
    k = jax.random.split(key, 3)
    return sac.Batch(jax.random.normal(k[0], (16, 3)), jax.random.uniform(k[1], (16, 2), minval=-1, maxval=1),
                     jax.random.normal(k[2], (16,)), jnp.full((16,), 0.9), jax.random.normal(k[0], (16, 3)))


def test_target_moves_only_every_period_and_by_tau():
    learner = _learner(period=3)
    state = learner.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    update = jax.jit(learner.update)
    leaf = lambda p: jax.tree_util.tree_leaves(p)[0]  # noqa: E731
    targets = [leaf(state.target_critic_params)]
    for i in range(3):
        state, _ = update(state, _batch(jax.random.PRNGKey(i)), jax.random.PRNGKey(10 + i))
        targets.append(leaf(state.target_critic_params))
    np.testing.assert_array_equal(targets[1], targets[0])
    np.testing.assert_array_equal(targets[2], targets[0])
    # At update 3: target = 0.5 * old target + 0.5 * online.
    np.testing.assert_allclose(targets[3], 0.5 * targets[0] + 0.5 * leaf(state.critic_params), rtol=1e-5)


def test_learned_alpha_moves_fixed_alpha_does_not():
    for fixed, moves in ((None, True), (0.01, False)):
        learner = _learner(period=1, fixed_alpha=fixed)
        state = learner.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
        new, m = jax.jit(learner.update)(state, _batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2))
        assert (float(new.log_alpha) != float(state.log_alpha)) == moves
        assert float(m["alpha"]) == pytest.approx(1.0 if fixed is None else fixed)
