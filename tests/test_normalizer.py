"""The running observation statistics (sac.normalize_observations) against numpy, with and without jit, and the
agents' wiring: with statistics on, acting and learning are exactly acting and learning on the normalised
observation with them off, while the replay and the option transitions keep the raw one."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from hidio_jax import config as config_lib
from hidio_jax import normalizer
from hidio_jax import replay as rb
from hidio_jax.agents.hidio import HIDIOAgent
from hidio_jax.agents.sac import SACAgent
from tests.test_hidio import _simulate

OBS, ACT = 2, 1


class StatsTest(chex.TestCase):
    @chex.variants(with_jit=True, without_jit=True)
    def test_batches_merge_into_the_moments_of_them_all(self):
        rng = np.random.default_rng(0)
        x = (rng.normal(size=(37, 3)) * [1.0, 50.0, 1e-4] + [0.0, -20.0, 3.0]).astype(np.float32)
        update = self.variant(normalizer.update)
        stats = normalizer.init(3)
        for lo, hi in ((0, 1), (1, 9), (9, 37)):  # one row, then uneven batches, as rollouts of any size give
            stats = update(stats, jnp.asarray(x[lo:hi]))
        assert float(stats.count) == 37
        np.testing.assert_allclose(stats.mean, x.mean(0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(normalizer.std(stats)[:2], x.std(0)[:2], rtol=1e-4)
        # A dim that barely moves is divided by the floor, not by ~0.
        assert float(normalizer.std(stats)[2]) == pytest.approx(normalizer.STD_MIN)

    @chex.variants(with_jit=True, without_jit=True)
    def test_normalize_centres_scales_and_clips(self):
        stats = normalizer.update(normalizer.init(2), jnp.asarray([[1.0, 10.0], [3.0, 30.0]]))  # mean 2, 20; std 1, 10
        out = self.variant(normalizer.normalize)(stats, jnp.asarray([[4.0, 0.0], [2.0, 1e4]]))
        np.testing.assert_allclose(out, [[2.0, -2.0], [0.0, normalizer.CLIP]], rtol=1e-6)

    def test_off_and_unseen_are_the_identity(self):
        x = jnp.asarray([[4.0, -7.0]])
        assert normalizer.normalize(None, x) is x and normalizer.update(None, x) is None
        np.testing.assert_array_equal(normalizer.normalize(normalizer.init(2), 10 * x), 10 * x)  # count 0: unclipped


def _config(algo, normalize):
    return config_lib.experiment_config("pusher", algo, {
        "hidio.option_length": 3, "hidio.option_dim": 2, "sac.hidden": (8,), "hidio.worker_hidden": (8,),
        "hidio.worker_embed": 8, "hidio.discriminator_hidden": (8,), "sac.batch_size": 16,
        "sac.normalize_observations": normalize})


def _stats():
    """Statistics far from the identity: mean (3, -40), std (2, 25)."""
    x = jnp.asarray([[1.0, -65.0], [5.0, -15.0]])
    return normalizer.update(normalizer.init(OBS), x)


def _scaled(tree, stats, keys=("obs", "next_obs")):
    return {k: (normalizer.normalize(stats, v) if k in keys else v) for k, v in tree.items()}


def test_hidio_reads_the_normalised_observation_everywhere():
    plain_agent = HIDIOAgent.from_config(_config("hidio", False), OBS, ACT)
    agent = HIDIOAgent.from_config(_config("hidio", True), OBS, ACT)
    plain, records = _simulate(plain_agent)[::2]
    state = agent.init(jax.random.PRNGKey(0))
    assert state.obs_norm is not None and plain.obs_norm is None
    state = state.replace(obs_norm=_stats())
    chex.assert_trees_all_equal(state.replace(obs_norm=None), plain)  # the same params: only the statistics differ

    # Acting: the scheduler and the worker read the normalised observation; the option's s_{h,0} stays raw.
    obs = jnp.asarray([[0.0, 0.5], [1000.0, -3.0]])
    carry = agent.init_carry(2)
    a, c = agent.act(state, carry, obs, jax.random.PRNGKey(1), False)
    a0, c0 = plain_agent.act(plain, carry, normalizer.normalize(state.obs_norm, obs), jax.random.PRNGKey(1), False)
    np.testing.assert_allclose(a, a0, rtol=1e-6)
    np.testing.assert_allclose(c.option, c0.option, rtol=1e-6)
    np.testing.assert_allclose(c.states, c0.states, rtol=1e-6)
    np.testing.assert_array_equal(c.start_obs, obs)

    # Learning: the discriminator, the worker and the scheduler train on the normalised windows and transitions.
    T = records["obs"].shape[0]
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], records), T), records)
    sample = agent.sample(state, replay, jax.random.PRNGKey(2))
    new, m = jax.jit(agent.learn)(state, sample, jax.random.PRNGKey(3))
    scaled = {**sample, "window": _scaled(sample["window"], state.obs_norm),
              "options": _scaled(sample["options"], state.obs_norm)}
    new0, m0 = jax.jit(plain_agent.learn)(plain, scaled, jax.random.PRNGKey(3))
    chex.assert_trees_all_close(new.replace(obs_norm=None), new0, rtol=1e-5, atol=1e-6)
    chex.assert_trees_all_close(m, m0, rtol=1e-5, atol=1e-6)
    chex.assert_trees_all_equal(new.obs_norm, state.obs_norm)  # learning leaves the statistics alone

    # The discriminator outside learning (recognise) reads a raw sub-trajectory as learning reads its window,
    # zero padding included (state_concat reads every slot).
    concat = dataclasses.replace(agent, feature="state_concat", features=("state_concat",))
    raw_sub = agent.worker_batch(sample["window"], jnp.zeros((16, 2)), state.hypers)[3]
    norm_sub = agent.worker_batch(scaled["window"], jnp.zeros((16, 2)), state.hypers)[3]
    assert float(jnp.max(jnp.abs(norm_sub.states - raw_sub.states))) > 1.0
    for a_ in (agent, concat):
        params = a_.disc.init(jax.random.PRNGKey(4), jnp.zeros((1, a_.disc_input_size)))
        st = state.replace(disc_params=params)
        np.testing.assert_allclose(a_.recognise(st, raw_sub),
                                   a_.disc.apply(params, a_.disc_input(st.hypers, norm_sub)), rtol=1e-5, atol=1e-6)

    # The rollout's records, raw, are what the statistics take in; the policy carries them.
    grown = agent.update_obs_stats(state, records)
    assert float(grown.obs_norm.count) == float(state.obs_norm.count) + T * 2
    assert set(agent.policy_params(state)) == {"scheduler", "worker", "obs_norm"}
    assert set(plain_agent.policy_params(plain)) == {"scheduler", "worker"}
    back = agent.with_policy(agent.init(jax.random.PRNGKey(9)), agent.policy_params(state))
    chex.assert_trees_all_equal(back.obs_norm, state.obs_norm)


def test_sac_reads_the_normalised_observation_and_replays_the_raw_one():
    plain_agent = SACAgent.from_config(_config("sac", False), OBS, ACT)
    agent = SACAgent.from_config(_config("sac", True), OBS, ACT)
    state = agent.init(jax.random.PRNGKey(0)).replace(obs_norm=_stats())
    plain = plain_agent.init(jax.random.PRNGKey(0))
    obs = jnp.asarray([[0.0, 0.5], [1000.0, -3.0]])
    a, _ = agent.act(state, (), obs, jax.random.PRNGKey(1), False)
    a0, _ = plain_agent.act(plain, (), normalizer.normalize(state.obs_norm, obs), jax.random.PRNGKey(1), False)
    np.testing.assert_allclose(a, a0, rtol=1e-6)

    nxt = State(None, obs + 1.0, jnp.ones(2), jnp.zeros(2), {}, {"termination": jnp.zeros(2), "final_obs": obs + 1})
    _, record = agent.observe(state, (), obs, a, nxt)
    np.testing.assert_array_equal(record["obs"], obs)  # the replay holds the raw observation
    records = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 4), record)
    replay = agent.insert(agent.init_replay(record, 4), records)
    sample = rb.sample(replay, jax.random.PRNGKey(2), 16)
    new, m = agent.learn(state, sample, jax.random.PRNGKey(3))
    new0, m0 = plain_agent.learn(plain, _scaled(sample, state.obs_norm), jax.random.PRNGKey(3))
    chex.assert_trees_all_close(new.replace(obs_norm=None), new0, rtol=1e-5, atol=1e-6)
    chex.assert_trees_all_close(m, m0, rtol=1e-5, atol=1e-6)
    chex.assert_trees_all_equal(new.obs_norm, state.obs_norm)
    assert set(agent.policy_params(state)) == {"actor", "obs_norm"}


def test_the_arm_tasks_normalise_for_every_algo_and_a_set_turns_it_off():
    for env in ("reacher", "pusher"):
        for algo in config_lib.ALGOS:
            assert config_lib.experiment_config(env, algo).sac.normalize_observations is True
    assert config_lib.experiment_config("goal_task", "hidio").sac.normalize_observations is False
    assert config_lib.SACConfig().normalize_observations is False  # an old saved config without it: raw
    off = config_lib.experiment_config("reacher", "sac", {"sac.normalize_observations": "false"})
    assert off.sac.normalize_observations is False
