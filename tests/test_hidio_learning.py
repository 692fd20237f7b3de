"""HIDIO discovers options on the CPU. With options drawn uniformly and held K steps (the scheduler out of the
loop), the discriminator's loss must fall far below that of the best discriminator that ignores its input
(predicting E[u] = 0: loss D * Var(u) = D / 3), and on fresh rollouts with each option held for a whole episode,
the discriminator must recognise the option the deterministic worker is following, and the options' end-effector
paths must differ. The option picture of that checkpoint is drawn on the way, and its option replay is read back
in time order (experiments/scheduler_replay.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import option_pictures, scheduler_replay
from hidio_jax import checkpoint as ckpt
from hidio_jax import config as config_lib
from hidio_jax import features as feats
from hidio_jax.experiment import build

D = 2
CHANCE = D / 3.0
# At 100K env steps the loss is at 0.08 of chance and a held option's error at 0.02 (2 CPU cores: a 45 s compile,
# then about 20 s of training): both far below the bounds of 0.25.
STEPS = 100_000


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    cfg = config_lib.experiment_config("reacher", "hidio", {
        "loop.num_envs": 32, "loop.rollout_length": 12, "loop.updates_per_iteration": 24, "loop.warmup_steps": 1536,
        "loop.iterations_per_call": 16, "loop.replay_size": 64_000, "loop.eval_episodes": 4,
        "sac.batch_size": 128, "sac.hidden": (64, 64), "sac.learning_rate": 1e-3, "sac.tau": 0.005,
        "hidio.option_dim": D, "hidio.worker_hidden": (64, 64), "hidio.worker_embed": 64,
        "hidio.discriminator_hidden": (32, 32), "hidio.uniform_options": True, "hidio.feature": "state_action",
    }, env_overrides={"episode_length": 48, "integrator": "euler"})  # HIDIO's learning, not the arm's RK4: Euler
    # compiles Reacher's programs 2.5x faster (2 CPU cores)
    exp = build(cfg)
    state = exp.trainer.init(jax.random.PRNGKey(0))
    losses = []
    while int(state.env_steps) < STEPS:
        state, m = exp.trainer.chunk(state)
        trained = np.asarray(m["trained"]) > 0
        losses.extend(np.asarray(m["disc_loss"])[trained].tolist())
    run = tmp_path_factory.mktemp("hidio_run")
    saver = ckpt.Checkpointer(str(run))
    saver.save(int(state.env_steps), state, exp.config, exp.agent.policy_params(state.agent), with_replay=True)
    saver.close()
    return exp, state, losses, run


def test_discriminator_loss_falls_far_below_an_input_blind_one(trained):
    _, _, losses, _ = trained
    first, last = np.mean(losses[:16]), np.mean(losses[-16:])
    assert first > 0.8 * CHANCE  # it starts near chance: nothing to recognise yet
    assert last < 0.25 * CHANCE, (first, last)


def test_held_options_are_recognised_on_fresh_rollouts_and_pictured(trained, tmp_path):
    exp, state, _, run = trained
    n = 16
    # From the checkpoint, as a user makes option pictures: 16 uniform options, each held for a whole episode
    # from one shared start, the worker deterministic.
    result = option_pictures.option_paths(str(run), n, seed=42)
    options = jnp.asarray(result["options"])
    obs, actions = jnp.asarray(result["rollout"]["obs"]), jnp.asarray(result["rollout"]["actions"])
    T = actions.shape[0]
    K = exp.config.hidio.option_length
    # The state_action feature of every step: (a_t, s_{t+1}).
    states = jnp.zeros((T * n, K + 1, obs.shape[-1])).at[:, 0].set(obs[:-1].reshape(T * n, -1))
    states = states.at[:, 1].set(obs[1:].reshape(T * n, -1))
    acts = jnp.zeros((T * n, K, actions.shape[-1])).at[:, 0].set(actions.reshape(T * n, -1))
    sub = feats.SubTrajectory(states, acts, jnp.zeros(T * n, jnp.int32))
    pred = exp.agent.recognise(state.agent, sub).reshape(T, n, D)
    err = float(jnp.mean(jnp.sum(jnp.square(pred - options[None]), -1)))
    assert err < 0.25 * CHANCE, err
    # Different options, different end-effector paths from the same start.
    ends = np.asarray([p[-1] for p in result["paths"]["end effector"]])
    assert np.linalg.norm(ends - ends.mean(0), axis=1).mean() > 0.05
    out = tmp_path / "options.png"
    option_pictures.plot(result, str(out))
    assert out.stat().st_size > 5000


def test_the_option_replay_reads_back_in_time_order(trained):
    exp, state, _, run = trained
    # Each option's next start is the next option's start, but where an episode ended: with 48-step episodes and
    # K = 3, every 16th option of each env, whatever the ring's wrap point.
    data = scheduler_replay.ordered_options(state.replay.options)
    same = np.all(np.isclose(data["next_obs"][:-1], data["obs"][1:]), axis=-1)
    for env in range(same.shape[1]):
        cuts = np.flatnonzero(~same[:, env])
        assert len(cuts) > 10 and np.all(np.diff(cuts) == 48 // exp.config.hidio.option_length), (env, cuts[:20])
    report = scheduler_replay.replay_report(str(run), goal_reward=float(np.median(data["reward"])))
    assert report["options_held"] == data["reward"].size and report["env_steps"] == int(state.env_steps)
    assert report["goal_options"] == int((data["reward"] > np.median(data["reward"])).sum())
    assert np.isfinite(report["q_goal_mean"]) and np.isfinite(report["q_other_mean"])
