"""The envs keep brax's Env/State contract: brax's own training wrappers run them unchanged."""

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from brax.envs.wrappers import training

import envs_mjx


def test_brax_training_wrappers_run_our_env():
    # The contract is MjxEnv's (envs_mjx/base.py), every task's: the cheapest to compile stands for them. It never
    # terminates early, so every env reaches brax's horizon.
    env = envs_mjx.make("point_mass")
    assert isinstance(env, Env)
    wrapped = training.wrap(env, episode_length=5, action_repeat=1)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    assert isinstance(state, State) and state.obs.shape == (4, 6)
    step = jax.jit(wrapped.step)
    for _ in range(5):
        state = step(state, jnp.ones((4, 2)) * 0.2)
    # brax's EpisodeWrapper ends every episode at its own horizon; those our task did not end are truncated.
    assert np.all(np.asarray(state.done) == 1.0)
    assert np.all(np.asarray(state.info["steps"]) == 5)
    assert np.all(np.asarray(state.info["truncation"]) == 1.0)
    assert np.all(np.isfinite(np.asarray(state.obs)))
