"""HIDIO's pieces on hand-built data: the six features at every k, the worker's input (identical at acting and
training time, across episode starts, terminations inside an option and K = 1), R_h and gamma^K, the hard/soft
bootstrap masks, and intrinsic-reward relabelling."""


import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from hidio_jax import config as config_lib
from hidio_jax import features as feats
from hidio_jax import replay as rb
from hidio_jax.agents.hidio import HIDIOAgent

OBS, ACT = 2, 1


def _sub(k, K=3):
    """s_i = [i, 10 + i] for i <= k + 1 and a_i = [100 + i] for i <= k, zero padded, as the spec lays them out."""
    states = np.zeros((1, K + 1, OBS), np.float32)
    actions = np.zeros((1, K, ACT), np.float32)
    for i in range(k + 2):
        states[0, i] = [i, 10 + i]
    for i in range(k + 1):
        actions[0, i] = [100 + i]
    return feats.SubTrajectory(jnp.asarray(states), jnp.asarray(actions), jnp.asarray([k], jnp.int32))


@pytest.mark.parametrize("k", [0, 1, 2])
def test_each_feature_at_every_k(k):
    s = lambda i: [i, 10 + i]  # noqa: E731
    a = lambda i: [100 + i]  # noqa: E731
    pad_s = lambda n: [0.0] * (OBS * n)  # noqa: E731
    expect = {
        "state": s(k + 1),
        "action": s(0) + a(k),
        "state_diff": [1.0, 1.0],
        "state_action": a(k) + s(k + 1),
        "state_concat": sum((s(i) for i in range(k + 2)), []) + pad_s(3 - (k + 1)),
        "action_concat": s(0) + sum((a(i) for i in range(k + 1)), []) + [0.0] * (3 - (k + 1)),
    }
    assert set(expect) == set(feats.FEATURES)
    for name, want in expect.items():
        got = np.asarray(feats.feature(name, _sub(k)))[0]
        np.testing.assert_array_equal(got, np.asarray(want, np.float32), err_msg=name)
        assert got.shape[0] == feats.feature_size(name, OBS, ACT, 3)


def test_unknown_feature_is_refused_and_a_new_one_can_be_added():
    with pytest.raises(ValueError, match="unknown discriminator feature 'stat'.*state_action"):
        config_lib.experiment_config("pusher", "hidio", {"hidio.feature": "stat"})
    feats.register("last_action_only", lambda sub: sub.action(sub.k))
    try:
        cfg = config_lib.experiment_config("pusher", "hidio", {"hidio.feature": "last_action_only"})
        assert cfg.hidio.feature == "last_action_only"
        assert np.asarray(feats.feature("last_action_only", _sub(1)))[0].tolist() == [101.0]
    finally:
        del feats.FEATURES["last_action_only"]


def _agent(K=3, shortsighted="hard", gamma=0.9):
    cfg = config_lib.experiment_config("pusher", "hidio", {
        "hidio.option_length": K, "hidio.option_dim": 2, "hidio.shortsighted": shortsighted, "sac.gamma": gamma,
        "sac.hidden": (8,), "hidio.worker_hidden": (8,), "hidio.worker_embed": 8, "hidio.discriminator_hidden": (8,),
        "sac.batch_size": 16})
    return HIDIOAgent.from_config(cfg, OBS, ACT)


# Two envs for 10 steps: env 0's episode hits the time limit after step 6, env 1's terminates after step 3
# (inside an option, at k = 0 of its second option).
T, DONE = 10, {(6, 0): "truncation", (3, 1): "termination"}


def _simulate(agent, scale=1.0, action_moves=False):
    """Act and observe on synthetic observations; returns what the worker saw at each step and the records."""
    state = agent.init(jax.random.PRNGKey(0))
    carry = agent.init_carry(2)
    act, observe = jax.jit(agent.act), jax.jit(agent.observe)
    obs = jnp.asarray([[0.0, 0.5], [1000.0, 0.5]]) * scale
    seen, records = [], []
    for t in range(T):
        action, carry = act(state, carry, obs, jax.random.PRNGKey(t), True)
        seen.append(jax.device_get(agent.worker_input(carry.states, carry.actions, carry.k, carry.option,
                                                      agent.option_length)))
        term = jnp.asarray([float(DONE.get((t, n)) == "termination") for n in range(2)])
        done = jnp.asarray([float((t, n) in DONE) for n in range(2)])
        # With action_moves the action moves the first coordinate, so that every feature sees the behaviour.
        final_obs = obs + scale * (jnp.concatenate([action, jnp.ones_like(action)], -1) if action_moves else 1.0)
        nxt = State(None, final_obs, jnp.asarray([1.0 + t, 2.0 + t]), done, {},
                    {"termination": term, "final_obs": final_obs})
        carry, rec = observe(state, carry, obs, action, nxt)
        records.append(jax.device_get(rec))
        # After an episode end the next observation is a reset one, unrelated to the last.
        obs = jnp.where(done[:, None] > 0, obs + 500.0 * scale, final_obs)
    stacked = jax.tree_util.tree_map(lambda *x: np.stack(x), *records)
    return state, seen, stacked


@pytest.mark.parametrize("K", [1, 3])
def test_worker_input_is_identical_at_acting_and_training_time(K):
    agent = _agent(K)
    state, seen, records = _simulate(agent)
    steps = {k: v for k, v in records.items() if k != "sched"}
    buf = rb.insert(rb.init(jax.tree_util.tree_map(lambda x: x[0], steps), T), steps)
    for t in range(K - 1, T):
        for n in range(2):
            window = rb.gather(buf, jnp.asarray([t]), jnp.asarray([n]), K)
            inp, *_ = agent.worker_batch(window, jnp.zeros((1, 2)), state.hypers)
            for key in ("states", "actions", "steps_left", "option"):
                np.testing.assert_allclose(np.asarray(inp[key])[0], seen[t][key][n], err_msg=f"{key} t={t} n={n}")
    # The clock restarts on every episode reset, at k = 0 and with a fresh option.
    k = records["k"]
    assert k[4, 1] == 0 and k[7, 0] == 0
    if K == 3:
        assert k[:, 0].tolist() == [0, 1, 2, 0, 1, 2, 0, 0, 1, 2]
        assert k[:, 1].tolist() == [0, 1, 2, 0, 0, 1, 2, 0, 1, 2]


def test_a_sample_gathers_the_window_end_entries_once_and_trains_on_the_same_batch():
    from hidio_jax.agents.hidio import WINDOW_END_ONLY

    agent = _agent(K=3)
    state, _, records = _simulate(agent)
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], records), T), records)
    key = jax.random.PRNGKey(5)
    window = jax.jit(agent.sample)(state, replay, key)["window"]
    for name, x in window.items():
        assert x.shape[1] == (1 if name in WINDOW_END_ONLY else 3), name
    # The same draw with every entry W rows wide gives the same worker and discriminator batch, bit for bit.
    full = rb.sample_windows(replay.steps, jax.random.split(key)[0], agent.batch_size, 3, state.hypers.option_length)
    nxt_option = jnp.full((agent.batch_size, 2), 0.3)
    chex.assert_trees_all_equal(agent.worker_batch(window, nxt_option, state.hypers),
                                agent.worker_batch(full, nxt_option, state.hypers))


def test_option_transitions_carry_R_h_and_gamma_to_the_k():
    agent = _agent(K=3, gamma=0.9)
    _, _, records = _simulate(agent)
    ends = records["option_end"]
    sched = records["sched"]
    # env 0: options [0, 1, 2], [3, 4, 5], [6] (cut by the time limit), [7, 8, 9]; rewards r_t = 1 + t.
    assert np.flatnonzero(ends[:, 0]).tolist() == [2, 5, 6, 9]
    np.testing.assert_allclose(sched["reward"][5, 0], 4 + 0.9 * 5 + 0.81 * 6, rtol=1e-6)
    np.testing.assert_allclose(sched["discount"][5, 0], 0.9**3, rtol=1e-6)
    np.testing.assert_allclose(sched["reward"][6, 0], 7.0, rtol=1e-6)
    np.testing.assert_allclose(sched["discount"][6, 0], 0.9, rtol=1e-6)  # truncation: bootstrap, one step
    np.testing.assert_allclose(sched["obs"][5, 0], [3.0, 3.5])  # s_{h,0}, the option's first observation
    # env 1 terminates after step 3 at k = 0 of its second option: R_h = r_3, no bootstrap.
    assert np.flatnonzero(ends[:, 1]).tolist() == [2, 3, 6, 9]
    np.testing.assert_allclose(sched["reward"][3, 1], 5.0, rtol=1e-6)
    assert sched["discount"][3, 1] == 0.0


@pytest.mark.parametrize("shortsighted", ["hard", "soft"])
def test_shortsighted_bootstrap_masks(shortsighted):
    K = 3
    agent = _agent(K, shortsighted)
    state, _, records = _simulate(agent)
    steps = {k: v for k, v in records.items() if k != "sched"}
    buf = rb.insert(rb.init(jax.tree_util.tree_map(lambda x: x[0], steps), T), steps)
    t = jnp.arange(K - 1, T)
    for n in range(2):
        window = rb.gather(buf, t, jnp.full(t.shape, n), K)
        _, nxt, discount, _, _ = agent.worker_batch(window, jnp.full((t.shape[0], 2), 0.7), state.hypers)
        k = np.asarray(window["k"][:, -1])
        term = np.asarray(window["termination"][:, -1])
        if shortsighted == "hard":
            want = np.where(k == K - 1, 0.0, 1.0) * (1 - term)
        else:
            want = (1 - 1 / K) * (1 - term)
        np.testing.assert_allclose(np.asarray(discount), want, rtol=1e-6)
        # Across a boundary the next input is the new option's first step, with the scheduler's next option.
        boundary = k == K - 1
        assert np.all(np.asarray(nxt["steps_left"])[boundary] == K - 1)
        assert np.all(np.asarray(nxt["option"])[boundary] == 0.7)
        assert np.all(np.asarray(nxt["actions"])[boundary] == 0.0)
    assert np.any(np.asarray(buf.fields["termination"]) > 0)


def test_intrinsic_rewards_are_relabelled_with_the_current_discriminator():
    agent = _agent(K=3)
    state, _, records = _simulate(agent)
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], records), T), records)
    update = jax.jit(agent.update)
    _, m1 = update(state, replay, jax.random.PRNGKey(5))
    other = jax.tree_util.tree_map(lambda p: p + 0.5, state.disc_params)
    _, m2 = update(state.replace(disc_params=other), replay, jax.random.PRNGKey(5))
    assert float(m1["intrinsic_reward"]) != pytest.approx(float(m2["intrinsic_reward"]), abs=1e-4)
    assert float(m1["worker_critic_loss"]) != pytest.approx(float(m2["worker_critic_loss"]), abs=1e-6)
    # Same discriminator, same key: the same batch and the same rewards.
    _, m3 = update(state, replay, jax.random.PRNGKey(5))
    assert float(m3["intrinsic_reward"]) == pytest.approx(float(m1["intrinsic_reward"]))


@pytest.mark.parametrize("feature", list(feats.FEATURES))
def test_every_feature_trains_the_discriminator(feature):
    cfg = config_lib.experiment_config("pusher", "hidio", {
        "hidio.option_length": 3, "hidio.option_dim": 2, "hidio.feature": feature, "sac.hidden": (8,),
        "hidio.worker_hidden": (8,), "hidio.worker_embed": 8, "hidio.discriminator_hidden": (8,),
        "sac.batch_size": 16, "sac.learning_rate": 1e-2})
    agent = HIDIOAgent.from_config(cfg, OBS, ACT)
    state, _, records = _simulate(agent, scale=0.1, action_moves=True)
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], records), T), records)
    update = jax.jit(agent.update)
    losses = []
    for _ in range(60):  # one key: the same batch every step, which the discriminator must learn to fit
        state, m = update(state, replay, jax.random.PRNGKey(0))
        losses.append(float(m["disc_loss"]))
        assert all(np.isfinite(float(v)) for v in m.values())
    assert losses[-1] < 0.9 * losses[0], losses


def test_presampled_updates_are_the_same_updates():
    """loop.presample draws an iteration's replay gathers at once: the same samples and steps as drawing each in
    its update (the same keys), for HIDIO's windows, option transitions and scheduler warm-up flag."""
    from hidio_jax.loop import run_updates

    agent = _agent(K=3)
    state, _, records = _simulate(agent)
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], records), T), records)
    run = jax.jit(run_updates, static_argnums=(0, 4, 5))
    one_by_one = run(agent, state, replay, jax.random.PRNGKey(3), 4, False)
    presampled = run(agent, state, replay, jax.random.PRNGKey(3), 4, True)
    chex.assert_trees_all_close(presampled, one_by_one, rtol=1e-6, atol=1e-6)
    assert float(jnp.max(jnp.abs(one_by_one[1]["worker_critic_loss"]))) > 0


def _pretraining_agent(until, **overrides):
    cfg = config_lib.experiment_config("pusher", "hidio", {
        "hidio.option_length": 3, "hidio.option_dim": 2, "sac.hidden": (8,), "hidio.worker_hidden": (8,),
        "hidio.worker_embed": 8, "hidio.discriminator_hidden": (8,), "sac.batch_size": 16,
        "hidio.scheduler_warmup": 0, "hidio.pretrain_steps": until, **overrides})
    return HIDIOAgent.from_config(cfg, OBS, ACT)


def _changed(a, b) -> bool:
    return any(bool(jnp.any(x != y)) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b),
                                                     strict=True))


def test_pretraining_trains_the_worker_alone_then_only_the_scheduler():
    """The paper's pre-training baseline (section 4.3): before hidio.pretrain_steps the worker and the discriminator
    learn and the scheduler waits; from then on only the scheduler learns, the discriminator's loss still reported."""
    agent = _pretraining_agent(100)
    state, _, records = _simulate(agent)
    assert state.pretrain is not None and int(state.pretrain.until) == 100
    replay = agent.insert(agent.init_replay(jax.tree_util.tree_map(lambda x: x[0], records), T), records)
    update = jax.jit(agent.update)
    before = agent.with_env_steps(state, 99)
    after_pre, m_pre = update(before, replay, jax.random.PRNGKey(1))
    assert not _changed(after_pre.scheduler, before.scheduler)
    assert _changed(after_pre.worker, before.worker) and _changed(after_pre.disc_params, before.disc_params)
    assert float(m_pre["scheduler_critic_loss"]) == 0.0
    past = agent.with_env_steps(state, 100)
    after, m = update(past, replay, jax.random.PRNGKey(1))
    assert _changed(after.scheduler, past.scheduler)
    for part in ("worker", "disc_params", "disc_opt"):
        assert not _changed(getattr(after, part), getattr(past, part)), part
    assert float(m["scheduler_critic_loss"]) > 0 and float(m["disc_loss"]) > 0


def test_pretraining_options_are_uniform_whatever_the_scheduler():
    agent = _pretraining_agent(100)
    state = agent.init(jax.random.PRNGKey(0))
    other = state.replace(scheduler=state.scheduler.replace(
        actor_params=jax.tree_util.tree_map(lambda p: p + 3.0, state.scheduler.actor_params)))
    act = jax.jit(agent.act)
    obs, key = jnp.asarray([[0.0, 0.5], [1.0, -0.5]]), jax.random.PRNGKey(7)

    def options(s, env_steps):
        return np.asarray(act(agent.with_env_steps(s, env_steps), agent.init_carry(2), obs, key, False)[1].option)

    np.testing.assert_array_equal(options(state, 50), options(other, 50))  # drawn, not the scheduler's
    assert not np.allclose(options(state, 100), options(other, 100))  # the scheduler's own


def test_pretraining_fixes_the_observation_statistics_after_it():
    agent = _pretraining_agent(100, **{"sac.normalize_observations": True})
    state, _, records = _simulate(agent)
    grown = agent.update_obs_stats(agent.with_env_steps(state, 99), records)
    assert _changed(grown.obs_norm, state.obs_norm)
    fixed = agent.update_obs_stats(agent.with_env_steps(grown, 100), records)
    assert not _changed(fixed.obs_norm, grown.obs_norm)


def test_pretrain_steps_are_checked():
    with pytest.raises(ValueError, match="hidio.pretrain_steps must be >= 0 .* got -1"):
        config_lib.experiment_config("reacher", "hidio", {"hidio.pretrain_steps": -1}).validate()
    with pytest.raises(ValueError, match="hidio.pretrain_steps=10 with hidio.uniform_options=true"):
        config_lib.experiment_config("reacher", "hidio", {"hidio.pretrain_steps": 10,
                                                          "hidio.uniform_options": True}).validate()
    with pytest.raises(ValueError, match="hidio.pretrain_steps=100 is not below loop.total_steps=100"):
        config_lib.experiment_config("reacher", "hidio", {"hidio.pretrain_steps": 100,
                                                          "loop.total_steps": 100}).validate()
    # Without pre-training the state has no clock (that a clock at 0 is joint training: tests/test_sweep.py).
    agent = HIDIOAgent.from_config(config_lib.experiment_config("reacher", "hidio"), 4, 2)
    assert jax.eval_shape(agent.init, jax.random.PRNGKey(0)).pretrain is None  # traced only: no full-size init
