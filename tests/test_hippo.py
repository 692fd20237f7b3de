"""HiPPO (hidio_jax/agents/hippo.py, docs/baselines.md): the random time commitment and the manager's steps at
acting time, GAE and the hierarchical clipped objective against hand computations, the stored old log-likelihoods
against the learner's, the epoch's minibatches as a permutation; the config's paper values and refusals; and HiPPO
learning the dense PointMass in CPU time, its chunk traced once and its state through a checkpoint and back."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from hidio_jax import config as config_lib
from hidio_jax import replay as rb
from hidio_jax.agents import hippo
from hidio_jax.agents.hippo import HiPPOAgent
from hidio_jax.networks import bilinear_features
from tests.learning import check_checkpoint_round_trip, train_dense_point_mass


def _agent(pmin=2, pmax=4, latent=3, obs=3, act=2, rollout=8, minibatches=1, normalize=False):
    """An agent built by hand (no task), small networks."""
    return HiPPOAgent(obs, act, latent, pmin, pmax, rollout, 0.1, 1e-3, minibatches, 0.9, 0.5, 0.0, 1.0, 0.0, 1.0,
                      (8,), (8,), (8,), normalize)


def _step(obs, reward, done, term, final_obs):
    return State(None, obs, reward, done, {}, {"termination": term, "final_obs": final_obs})


def _simulate(agent, n, steps, dones=None, seed=0, state=None):
    """Act and observe on synthetic observations for `steps` steps of n envs; dones {(t, env): "termination" |
    "truncation"}. Returns the carries after each act and the records, stacked [T, N]."""
    dones = dones or {}
    state = agent.init(jax.random.PRNGKey(seed)) if state is None else state
    carry = agent.init_carry(n)
    act, observe = jax.jit(agent.act), jax.jit(agent.observe)
    obs = jnp.zeros((n, agent.obs_size)) + jnp.arange(agent.obs_size)
    carries, records = [], []
    for t in range(steps):
        action, carry = act(state, carry, obs, jax.random.fold_in(jax.random.PRNGKey(seed), t), False)
        carries.append(jax.device_get(carry))
        done = jnp.asarray([float((t, e) in dones) for e in range(n)])
        term = jnp.asarray([float(dones.get((t, e)) == "termination") for e in range(n)])
        nxt_obs = obs + 0.1
        carry, rec = observe(state, carry, obs, action, _step(nxt_obs, jnp.ones(n), done, term, nxt_obs))
        records.append(jax.device_get(rec))
        obs = jnp.where(done[:, None] > 0, 0.0, nxt_obs)
    stack = lambda *x: np.stack(x)  # noqa: E731
    return jax.tree_util.tree_map(stack, *carries), jax.tree_util.tree_map(stack, *records)


def test_the_bootstrap_is_the_skills_value_where_it_goes_on_and_the_managers_where_it_ends():
    """At every step the record's bootstrap at s' is b(s', tau', z) where the skill goes on (tau' its steps left,
    over p_max) and V_h(s', p' / p_max) where it ends, p' the next skill's period drawn ahead; and the next skill
    then lasts exactly that p'."""
    agent = _agent(pmin=2, pmax=4)
    state = agent.init(jax.random.PRNGKey(0))
    carries, rec = _simulate(agent, 2, 12, state=state)
    obs = np.zeros((12, 2, agent.obs_size)) + np.arange(agent.obs_size)
    for t in range(12):
        obs[t] = obs[t - 1] + 0.1 if t else obs[t]
    final = obs + 0.1  # _simulate's next observation, no episode ends here
    for t in range(12):
        left = carries.left[t] - 1
        goes_on = left > 0
        tau = np.where(goes_on, left, carries.next_period[t]) / 4
        v_h, b = agent._values(state.params, *agent._inputs(jnp.asarray(final[t], jnp.float32),
                                                           jnp.asarray(tau, jnp.float32), carries.z[t]))
        want = np.where(goes_on, b, v_h)
        np.testing.assert_allclose(rec["boot_h"][t], want, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(rec["boot_l"][t], want, rtol=1e-5, atol=1e-6)
        for e in np.flatnonzero(~goes_on):  # the skill ends: the next one lasts the period drawn ahead
            if t + 1 < 12:
                assert carries.left[t + 1, e] == carries.next_period[t, e]


# --- (a) the time commitment ----------------------------------------------------------------------------------
def test_the_manager_acts_at_episode_starts_and_exactly_when_its_skill_is_up():
    agent = _agent(pmin=2, pmax=4)
    # env 0's episode is cut by the time limit after step 5, env 1's terminates after step 2
    dones = {(5, 0): "truncation", (2, 1): "termination"}
    carries, rec = _simulate(agent, 2, 16, dones)
    for e in range(2):
        starts = {0} | {t + 1 for (t, env) in dones if env == e}
        t, expect = 0, []
        while t < 16:  # walk the skills: each lasts its drawn p (left at its first step), or to its episode's end
            expect.append(t)
            p = int(carries.left[t, e])
            assert 2 <= p <= 4 and carries.tau[t, e] == pytest.approx(p / 4)
            end = t + p
            cut = [s for s in starts if t < s < end]
            for k in range(t, min(cut + [end, 16])):  # within the skill: tau counts down, z is held
                assert carries.left[k, e] == p - (k - t) and carries.z[k, e] == carries.z[t, e]
                assert rec["tau"][k, e] == pytest.approx((p - (k - t)) / 4)
            t = min(cut + [end])
        assert np.flatnonzero(rec["manager"][:, e]).tolist() == expect, e
        assert set(starts) <= set(expect)
    assert np.flatnonzero(rec["manager"][:, 1]).tolist()[:2] == [0, 3]  # a reset starts a skill at once
    # The records hold the episode ends as they came: termination only where the env terminated.
    assert rec["done"][5, 0] == 1 and rec["termination"][5, 0] == 0
    assert rec["done"][2, 1] == 1 and rec["termination"][2, 1] == 1


def test_skill_durations_are_uniform_on_the_time_commitment_range():
    agent = _agent(pmin=3, pmax=7)
    _, rec = _simulate(agent, 256, 80, seed=3)
    lengths = []
    for e in range(256):
        starts = np.flatnonzero(rec["manager"][:, e])
        lengths += np.diff(starts).tolist()  # completed skills (no episode ends here)
    counts = np.bincount(lengths, minlength=9)
    assert counts[:3].sum() == 0 and counts[8:].sum() == 0
    n = counts.sum()
    assert n > 3000
    np.testing.assert_allclose(counts[3:8] / n, 0.2, atol=0.03)  # 5 values, about 3700 draws: sd ~0.007


# --- (b) GAE --------------------------------------------------------------------------------------------------
def test_gae_by_hand_with_a_termination_and_a_truncation():
    g, lam = 0.9, 0.5
    # Two envs, four steps; both episodes end after step 1: env 0 terminated, env 1 truncated (time limit).
    r = jnp.asarray([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]])
    v = jnp.asarray([[0.5, 0.5], [1.0, 1.0], [1.5, 1.5], [2.0, 2.0]])
    boot = jnp.asarray([[9.0, 9.0], [10.0, 10.0], [9.0, 9.0], [5.0, 5.0]])  # V(final obs) of each step
    done = jnp.asarray([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    term = jnp.asarray([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    nv = hippo.next_values(v, boot, done)
    # the next record's value, but the bootstrap at the episode's end (step 1) and at the rollout's (step 3)
    np.testing.assert_allclose(nv[:, 0], [1.0, 10.0, 2.0, 5.0])
    adv, ret = hippo.gae(r, v, nv, done, term, g, lam)
    d3 = 4.0 + g * 5.0 - 2.0  # the rollout's end bootstraps
    d2 = 3.0 + g * 2.0 - 1.5
    d1_term = 2.0 - 1.0  # terminated: no bootstrap
    d1_trunc = 2.0 + g * 10.0 - 1.0  # truncated: V(final obs)
    d0 = 1.0 + g * 1.0 - 0.5
    want0 = [d0 + g * lam * d1_term, d1_term, d2 + g * lam * d3, d3]
    want1 = [d0 + g * lam * d1_trunc, d1_trunc, d2 + g * lam * d3, d3]
    np.testing.assert_allclose(adv[:, 0], want0, rtol=1e-6)
    np.testing.assert_allclose(adv[:, 1], want1, rtol=1e-6)
    np.testing.assert_allclose(ret, adv + v, rtol=1e-6)
    # lambda = 1: the discounted return less the baseline, within the episode
    adv1, _ = hippo.gae(r, v, nv, done, term, g, 1.0)
    np.testing.assert_allclose(adv1[0, 0], 1.0 + g * 2.0 - 0.5, rtol=1e-6)
    np.testing.assert_allclose(adv1[2, 1], 3.0 + g * 4.0 + g * g * 5.0 - 1.5, rtol=1e-6)
    a = hippo.normalize_advantages(jnp.asarray([1.0, 2.0, 3.0, 6.0]))
    np.testing.assert_allclose(a, (np.asarray([1.0, 2.0, 3.0, 6.0]) - 3.0) / math.sqrt(3.5), rtol=1e-5)


# --- (c) the hierarchical objective ---------------------------------------------------------------------------
def test_the_hierarchical_clipped_objective_by_hand():
    manager = jnp.asarray([1.0, 0.0, 1.0])
    # The manager's ratios 0.5 / 0.4 = 1.25 and 1; at step 1 (no manager step) its log-probability is junk, which
    # must count for nothing.
    logp_h, old_h = jnp.log(jnp.asarray([0.5, 1.0, 0.3])), jnp.log(jnp.asarray([0.4, 1e-30, 0.3]))
    logp_h = logp_h.at[1].set(100.0)
    logp_l, old_l = jnp.log(jnp.asarray([0.8, 1.5, 1.0])), jnp.zeros(3)
    adv_h, adv_l = jnp.asarray([1.0, 5.0, -2.0]), jnp.asarray([1.0, -1.0, 3.0])
    obj, terms = hippo.hippo_objective(logp_h, old_h, logp_l, old_l, manager, adv_h, adv_l, 0.1, 2.5)
    manager_term = (min(1.25 * 1.0, 1.1 * 1.0) + min(1.0 * -2.0, 1.0 * -2.0)) / 2 / 2.5  # its 2 steps, mean period
    skill_term = (min(0.8, 0.9) + min(1.5 * -1.0, 1.1 * -1.0) + 3.0) / 3
    np.testing.assert_allclose(terms["manager"], manager_term, rtol=1e-6)
    np.testing.assert_allclose(terms["skill"], skill_term, rtol=1e-6)
    np.testing.assert_allclose(obj, manager_term + skill_term, rtol=1e-6)
    # a batch without a manager step: the skills' term alone
    obj0, _ = hippo.hippo_objective(logp_h, old_h, logp_l, old_l, jnp.zeros(3), adv_h, adv_l, 0.1, 2.5)
    np.testing.assert_allclose(obj0, skill_term, rtol=1e-6)


def test_stored_log_likelihoods_are_the_policys_by_hand():
    import dataclasses

    agent = dataclasses.replace(_agent(), init_std=0.5)  # a std other than 1, so log std's sign and scale count
    state = agent.init(jax.random.PRNGKey(0))
    obs = jax.random.normal(jax.random.PRNGKey(1), (4, 3))
    carry = agent.init_carry(4)
    a, c = agent.act(state, carry, obs, jax.random.PRNGKey(2), False)
    xin = jnp.concatenate([obs, c.tau[:, None]], -1)
    logits = agent._nets["manager"].apply(state.params["manager"], xin)
    p = jax.nn.softmax(logits)
    np.testing.assert_allclose(c.logp_h, np.log(np.asarray(p)[np.arange(4), np.asarray(c.z)]), rtol=1e-5)
    feats = bilinear_features(xin, jax.nn.one_hot(c.z, 3))
    assert feats.shape == (4, 4 + 3 + 12)
    np.testing.assert_allclose(feats[:, 7:].reshape(4, 4, 3), xin[:, :, None] * jax.nn.one_hot(c.z, 3)[:, None])
    mean, log_std = agent._nets["skill"].apply(state.params["skill"], feats)
    np.testing.assert_allclose(log_std, math.log(0.5), rtol=1e-6)
    want = np.sum(-0.5 * np.square(np.asarray(a - mean) / 0.5) - math.log(0.5) - 0.5 * math.log(2 * math.pi), -1)
    np.testing.assert_allclose(c.logp_l, want, rtol=1e-5)
    assert np.all(c.manager == 1.0)  # the first step of every env is the manager's


def test_an_epoch_is_a_permutation_of_the_rollout():
    agent = _agent(rollout=4, minibatches=4)
    t, n = 4, 2
    uid = jnp.arange(t * n, dtype=jnp.float32).reshape(t, n)
    zeros = jnp.zeros((t, n))
    rec = {"obs": jnp.stack([uid] * 3, -1), "tau": zeros, "z": jnp.zeros((t, n), jnp.int32), "manager": zeros,
           "action": jnp.zeros((t, n, 2)), "logp_h": zeros, "logp_l": zeros, "v_h": zeros, "v_l": zeros,
           "boot_h": zeros, "boot_l": zeros, "reward": uid, "done": zeros, "termination": zeros}
    replay = rb.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], rec), t), rec)
    assert bool(agent.can_train(replay))
    s1 = agent.sample(None, replay, jax.random.PRNGKey(0))
    s2 = agent.sample(None, replay, jax.random.PRNGKey(1))
    assert s1["obs"].shape == (4, 2, 3)
    ids1, ids2 = np.asarray(s1["obs"][..., 0]).ravel(), np.asarray(s2["obs"][..., 0]).ravel()
    assert sorted(ids1.tolist()) == list(range(8)) and sorted(ids2.tolist()) == list(range(8))
    assert ids1.tolist() != ids2.tolist()  # each epoch its own order
    # the advantages travel with their transitions
    full = agent.advantages(replay.fields)
    np.testing.assert_allclose(np.asarray(s1["adv_l"]).ravel(), np.asarray(full["adv_l"]).ravel()[ids1.astype(int)])
    with pytest.raises(ValueError, match="HiPPO's replay holds one rollout: 5 rows for a rollout of 4"):
        agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], rec), 5)


def test_presampled_epochs_compute_the_advantages_once():
    """loop.presample draws every epoch's minibatches with one vmap over the epochs' keys. The advantages depend on
    the rollout alone, so vmap leaves their GAE scans unbatched: one [T, N] pass per level per iteration, not one per
    epoch."""
    agent = _agent(rollout=4, minibatches=2)
    t, n = 4, 2
    zeros = jnp.zeros((t, n))
    rec = {"obs": jnp.zeros((t, n, 3)), "tau": zeros, "z": jnp.zeros((t, n), jnp.int32), "manager": zeros,
           "action": jnp.zeros((t, n, 2)), "logp_h": zeros, "logp_l": zeros, "v_h": zeros, "v_l": zeros,
           "boot_h": zeros, "boot_l": zeros, "reward": zeros, "done": zeros, "termination": zeros}
    replay = rb.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], rec), t), rec)
    keys = jax.random.split(jax.random.PRNGKey(0), 7)
    jaxpr = jax.make_jaxpr(lambda r, k: jax.vmap(lambda kk: agent.sample(None, r, kk))(k))(replay, keys)
    scans = [e for e in jaxpr.jaxpr.eqns if e.primitive.name == "scan"]
    assert len(scans) == 2  # GAE for the manager and for the skills
    for e in scans:
        assert [v.aval.shape for v in e.outvars] == [(n,), (t, n)]  # no epoch axis


# --- the config ------------------------------------------------------------------------------------------------
def test_paper_values_per_task_and_json_round_trip():
    arm, gt = config_lib.experiment_config("pusher", "hippo"), config_lib.experiment_config("goal_task", "hippo")
    h = arm.hippo
    assert (h.latent_dim, h.clip, h.time_commitment, h.learning_rate, h.epochs) == (10, 0.1, (3, 7), 3e-4, 25)
    assert (h.hidden, h.manager_hidden) == ((256, 256), (128, 64))
    g = gt.hippo
    assert (g.latent_dim, g.clip, g.time_commitment, g.epochs, g.hidden, g.manager_hidden) == \
        (8, 0.05, (2, 5), 50, (64, 64), (32, 32))
    # The loop follows from it: no warm-up, one rollout held, an update per epoch.
    assert arm.loop.warmup_steps == 0 and arm.loop.updates_per_iteration == 25
    assert arm.loop.replay_rows == arm.loop.rollout_length and arm.replay_ratio == 25
    cfg = config_lib.experiment_config("point_mass", "hippo", {"loop.num_envs": 8, "hippo.epochs": 3})
    assert cfg.loop.replay_size == 8 * cfg.loop.rollout_length and cfg.loop.updates_per_iteration == 3
    assert "hippo" not in config_lib.experiment_config("pusher", "sac").to_dict()
    assert "hippo" not in config_lib.experiment_config("pusher", "hiro").to_dict()
    back = config_lib.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg and back.hash() == cfg.hash()


@pytest.mark.parametrize("overrides, match", [
    ({"hippo.latent_dim": 0}, r"hippo.latent_dim must be >= 1 \(the number of skills\), got 0"),
    ({"hippo.time_commitment": "5,2"}, r"hippo.time_commitment must be \(p_min, p_max\) with 1 <= p_min <= p_max, "
                                       r"e.g. \(3, 7\); got \(5, 2\)"),
    ({"hippo.time_commitment": ""}, r"hippo.time_commitment must be .*got \(\)"),
    ({"hippo.time_commitment": "0,3"}, r"hippo.time_commitment must be .*got \(0, 3\)"),
    ({"hippo.clip": 0}, r"hippo.clip \(PPO's epsilon\) must be a finite number > 0, e.g. 0.1; got 0.0"),
    ({"hippo.gae_lambda": 1.5}, r"hippo.gae_lambda must be in \[0, 1\]"),
    ({"hippo.minibatches": 7}, r"hippo.minibatches=7 does not divide a rollout's"),
    ({"loop.warmup_steps": 100}, r"algo hippo learns on-policy from one rollout: loop.warmup_steps=100 \(needs 0\)"),
    ({"loop.replay_size": 10**6}, r"loop.replay_size=1000000 \(needs"),
    ({"hippo.latentdim": 3}, "unknown config key 'hippo.latentdim'"),
])
def test_bad_hippo_config_is_refused(overrides, match):
    with pytest.raises(ValueError, match=match):
        config_lib.experiment_config("point_mass", "hippo", overrides)


# --- (d, e, f) learning, one trace, a checkpoint ---------------------------------------------------------------
STEPS = 64_000
OVERRIDES = {
    "loop.num_envs": 32, "loop.rollout_length": 50, "loop.iterations_per_call": 10, "loop.eval_episodes": 32,
    "hippo.epochs": 10, "hippo.minibatches": 4, "hippo.learning_rate": 1e-3, "hippo.latent_dim": 4,
    "hippo.time_commitment": (2, 4), "hippo.hidden": (32, 32), "hippo.manager_hidden": (16,),
    "hippo.value_hidden": (32, 32), "sac.normalize_observations": True,
}


@pytest.fixture(scope="module")
def trained():
    return train_dense_point_mass("hippo", OVERRIDES, STEPS)


def test_hippo_learns_dense_point_mass_and_compiles_once(trained):
    exp, state, untrained, final, metrics, traces = trained
    assert traces == 1, "the training chunk was traced more than once"
    # Untrained, this seed's deterministic policy ends within 0.1 of the goal in at most 1 of 32 episodes; trained,
    # in most of them.
    assert float(untrained["success_rate"]) <= 1 / 32
    assert float(final["success_rate"]) >= 0.5, (untrained, final)
    assert float(final["return_mean"]) > float(untrained["return_mean"]) + 20.0
    first, last = metrics[0], metrics[-1]
    assert np.all(first["trained"] == 1.0)  # from the first iteration: no warm-up
    for k in ("loss", "value_loss", "skill_objective", "manager_objective"):
        assert np.all(np.isfinite(last[k])), k
    assert np.all(np.abs(last["skill_approx_kl"]) < 0.05)  # the clipped steps stay near the acting policy
    # 32 envs x 50 steps: a skill lasts 3 steps on average, and every episode (50 steps) starts one.
    assert np.mean(last["skill_switches"]) == pytest.approx(32 * 50 / 3, rel=0.1)


def test_the_updates_read_the_rollout_as_it_was_acted():
    """The records' old log-probabilities are the learner's at the acting parameters and observation statistics,
    though the statistics take the rollout in before the updates (loop.Trainer.iteration): every ratio is 1."""
    agent = _agent(rollout=6, normalize=True)
    state = agent.init(jax.random.PRNGKey(0))
    seen = jax.random.normal(jax.random.PRNGKey(1), (6, 4, 3)) * 3.0 + 1.0
    state = agent.with_env_steps(agent.update_obs_stats(state, {"obs": seen}), 0)  # an iteration's acting state
    assert float(state.obs_norm.count) == 24
    _, rec = _simulate(agent, 4, 6, {(2, 0): "termination"}, state=state)
    rec = jax.tree_util.tree_map(jnp.asarray, rec)
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], rec), 6), rec)
    after = agent.update_obs_stats(state, rec)
    assert float(after.obs_norm_next.count) == 48 and float(after.obs_norm.count) == 24  # learning reads the latter
    mb = jax.tree_util.tree_map(lambda x: x[0], agent.sample(after, replay, jax.random.PRNGKey(2)))
    _, m = agent.loss(after.params, after.obs_norm, mb)
    np.testing.assert_allclose(float(m["skill_approx_kl"]), 0.0, atol=1e-6)
    assert float(m["skill_clip_fraction"]) == 0.0
    # the manager's term at ratio 1 is its advantages' mean over its steps, over the mean period
    mask = np.asarray(mb["manager"])
    np.testing.assert_allclose(float(m["manager_objective"]),
                               np.sum(mask * np.asarray(mb["adv_h"])) / mask.sum() / agent.mean_period, rtol=1e-5)
    # read at the statistics with the rollout added, the same records would not be the acting policy's
    _, m_next = agent.loss(after.params, after.obs_norm_next, mb)
    assert abs(float(m_next["skill_approx_kl"])) > 1e-4
    # the next iteration acts with them
    assert float(agent.with_env_steps(after, 0).obs_norm.count) == 48


def test_the_hippo_state_round_trips_a_checkpoint(trained, tmp_path):
    check_checkpoint_round_trip(trained, tmp_path)
