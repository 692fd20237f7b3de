"""Flat SAC learns: on a dense-reward PointMass (reward -distance + the sparse hit; the machinery's cheap task,
envs_mjx.DEV_NAMES: the learner, not a paper task's physics, is under test, and the paper tasks' learning is the
reproduction's), across 2 seeds, the deterministic policy ends far above the same policy before training (a random
network). The same compiled training chunk serves both seeds: the trace-count check (a run compiles its training
step once) rides on it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hidio_jax import config as config_lib
from hidio_jax.experiment import build
from hidio_jax.loop import TRACE_COUNTS
from hidio_jax.runner import summarize

STEPS = 48_000
OVERRIDES = {
    "loop.num_envs": 32, "loop.rollout_length": 10, "loop.updates_per_iteration": 50, "loop.warmup_steps": 2000,
    "loop.iterations_per_call": 25, "loop.replay_size": 64_000, "loop.eval_episodes": 16,
    "sac.batch_size": 128, "sac.hidden": (64, 64), "sac.learning_rate": 1e-3, "sac.tau": 0.005,
    # alpha starts at e^-3: with per-step rewards near 1, alpha = 1 would drown them for the first updates.
    "sac.init_log_alpha": -3.0,
}


@pytest.fixture(scope="module")
def experiment():
    cfg = config_lib.experiment_config("point_mass", "sac", OVERRIDES,
                                       env_overrides={"distance_reward": 1.0, "episode_length": 50})
    return build(cfg)


def test_sac_beats_random_on_dense_point_mass_across_seeds_and_compiles_once(experiment):
    exp = experiment
    before = TRACE_COUNTS["chunk"]
    finals, untrained = [], []
    for seed in (0, 1):
        state = exp.trainer.init(jax.random.PRNGKey(seed))
        # The bar: the same evaluation of the randomly initialised policy (-29 and -38 over 50 steps for these
        # seeds: the mass drifts, away from the goal as often as towards it).
        untrained.append(float(exp.evaluate(state.agent, jax.random.PRNGKey(100 + seed))["return_mean"]))
        while int(state.env_steps) < STEPS:
            state, metrics = exp.trainer.chunk(state)
        assert np.all(np.isfinite(jax.device_get(metrics["critic_loss"])))
        ev = exp.evaluate(state.agent, jax.random.PRNGKey(100 + seed))
        finals.append(float(ev["return_mean"]))
    assert TRACE_COUNTS["chunk"] - before == 1, "the training chunk was traced more than once"
    # A policy that reaches and holds the goal scores above 0 (these seeds: 38 and 37, at most 50). A margin of 30
    # is far outside seed noise of either.
    for r, r0 in zip(finals, untrained, strict=True):
        assert r > r0 + 30.0, (finals, untrained)


def test_replay_holds_what_the_loop_collected(experiment):
    exp = experiment
    state = exp.trainer.init(jax.random.PRNGKey(7))
    state, metrics = exp.trainer.chunk(state)
    lp = exp.config.loop
    collected = lp.rollout_length * lp.iterations_per_call
    assert int(state.replay.size) == collected
    data = jax.device_get(state.replay.fields)
    # Within an episode the next observation of row t is the observation of row t + 1, for every env; at the
    # time limit (every 50 steps, all envs at once) it is the true last observation, not the reset one.
    same = np.all(np.isclose(data["next_obs"][:collected - 1], data["obs"][1:collected]), axis=-1)
    boundary = (np.arange(1, collected) % exp.env.episode_length) == 0
    assert np.all(same[~boundary]) and not np.any(same[boundary])
    assert not np.any(data["termination"][:collected])
    assert jnp.all(jnp.isfinite(state.replay.fields["obs"]))
    # The chunk's record holds the task's terms as per-transition means, and they make up the reward it stored.
    record = summarize(metrics)
    terms = record["task_reward_goal"] + record["task_reward_action"] - record["task_distance"]  # distance_reward 1
    assert record["task_distance"] > 0.1 and record["task_nonfinite_physics"] == 0.0
    assert terms == pytest.approx(float(data["reward"][:collected].mean()), rel=1e-4, abs=1e-5)
