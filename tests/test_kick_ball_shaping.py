"""experiments/kick_ball_shaping.py: KickBall's reward plus the potential difference, on KickBall's own jitted step
(one compile of its reset and its step, no training)."""

import jax
import numpy as np
import pytest

import envs_mjx
from experiments.kick_ball_shaping import KickBallShaping
from hidio_jax import config as config_lib
from hidio_jax.experiment import build


def _potential(state) -> float:
    """Phi from qpos alone: the ball's centre is above its model frame, so the plane's distances are its centre's."""
    q = np.asarray(state.pipeline_state.qpos, np.float64)
    robot, ball = q[0:2], q[3:5]
    return -(np.hypot(ball[0] + 5.0, ball[1]) + np.linalg.norm(robot - ball))


def test_the_shaped_reward_is_kick_balls_plus_the_potential_difference():
    env = envs_mjx.make("kick_ball")
    shaped = KickBallShaping(env, weight=0.5)
    s = shaped.reset(jax.random.PRNGKey(2))
    assert float(s.metrics["reward_shaping"]) == 0.0 and set(s.metrics) == set(shaped.metric_names)
    moved = 0.0
    for action in ([1.0, 1.0], [-1.0, 1.0]):
        # Both step the state through the env's one jitted step; the wrapper's arithmetic runs eagerly.
        base, nxt = env.step(s, np.float32(action)), shaped.step(s, np.float32(action))
        term = 0.5 * (_potential(nxt) - _potential(s))
        assert float(nxt.metrics["reward_shaping"]) == pytest.approx(term, abs=1e-5)
        assert float(nxt.reward) == pytest.approx(float(base.reward) + term, abs=1e-5)
        np.testing.assert_array_equal(nxt.obs, base.obs)
        assert float(nxt.done) == float(base.done)
        moved += abs(term)
        s = nxt
    assert moved > 1e-4  # the robot moved: the term was not trivially 0
    exp = build(config_lib.experiment_config("kick_ball", "sac", {"loop.num_envs": 2}), env=shaped)
    assert exp.env is shaped and "reward_shaping" in exp.trainer.env.task_metrics
    with pytest.raises(ValueError, match="weight must be a finite number >= 0"):
        KickBallShaping(env, weight=-1.0)
