"""HIDIO discovers options on the CPU. With options drawn uniformly and held K steps (the scheduler out of the
loop), the discriminator's loss must fall far below that of the best discriminator that ignores its input
(predicting E[u] = 0: loss D * Var(u) = D / 3), and on fresh rollouts with each option held for a whole episode,
the discriminator must recognise the option the deterministic worker is following."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hidio_jax import config as config_lib
from hidio_jax import features as feats
from hidio_jax.evaluate import make_option_rollout
from hidio_jax.experiment import build

D = 2
CHANCE = D / 3.0
STEPS = 160_000


@pytest.fixture(scope="module")
def trained():
    cfg = config_lib.experiment_config("reacher", "hidio", {
        "loop.num_envs": 32, "loop.rollout_length": 12, "loop.updates_per_iteration": 24, "loop.warmup_steps": 1536,
        "loop.iterations_per_call": 16, "loop.replay_size": 64_000, "loop.eval_episodes": 4,
        "sac.batch_size": 128, "sac.hidden": (64, 64), "sac.learning_rate": 1e-3, "sac.tau": 0.005,
        "hidio.option_dim": D, "hidio.worker_hidden": (64, 64), "hidio.worker_embed": 64,
        "hidio.discriminator_hidden": (32, 32), "hidio.uniform_options": True, "hidio.feature": "state_action",
    }, env_overrides={"episode_length": 48})
    exp = build(cfg)
    state = exp.trainer.init(jax.random.PRNGKey(0))
    losses = []
    while int(state.env_steps) < STEPS:
        state, m = exp.trainer.chunk(state)
        trained = np.asarray(m["trained"]) > 0
        losses.extend(np.asarray(m["disc_loss"])[trained].tolist())
    return exp, state, losses


def test_discriminator_loss_falls_far_below_an_input_blind_one(trained):
    _, _, losses = trained
    first, last = np.mean(losses[:16]), np.mean(losses[-16:])
    assert first > 0.8 * CHANCE  # it starts near chance: nothing to recognise yet
    assert last < 0.25 * CHANCE, (first, last)


def test_held_options_are_recognised_on_fresh_rollouts(trained):
    exp, state, _ = trained
    n = 16
    options = jax.random.uniform(jax.random.PRNGKey(42), (n, D), minval=-1.0, maxval=1.0)
    roll = make_option_rollout(exp.env, exp.agent, n)(state.agent, options, jax.random.PRNGKey(43))
    obs, actions = roll["obs"], roll["actions"]
    T = actions.shape[0]
    K = exp.config.hidio.option_length
    # The state_action feature of every step: (a_t, s_{t+1}).
    states = jnp.zeros((T * n, K + 1, obs.shape[-1])).at[:, 0].set(obs[:-1].reshape(T * n, -1))
    states = states.at[:, 1].set(obs[1:].reshape(T * n, -1))
    acts = jnp.zeros((T * n, K, actions.shape[-1])).at[:, 0].set(actions.reshape(T * n, -1))
    x = feats.feature("state_action", feats.SubTrajectory(states, acts, jnp.zeros(T * n, jnp.int32)))
    pred = exp.agent.disc.apply(state.agent.disc_params, x).reshape(T, n, D)
    err = float(jnp.mean(jnp.sum(jnp.square(pred - options[None]), -1)))
    assert err < 0.25 * CHANCE, err
    # Different options, different behaviour: the worker's actions differ across options far more than an
    # option's actions vary over its episode.
    between = float(jnp.mean(jnp.var(actions.mean(0), axis=0)))
    assert between > 0.05, between
