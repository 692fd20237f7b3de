"""experiments/ball_bounce.py: KickBall's ball as the spec has it hardly bounces off a wall; a contact damping ratio
below 1 makes it bounce; bad input is refused."""

import pytest

import envs_mjx
from experiments import ball_bounce


@pytest.fixture(scope="module")
def env():
    return envs_mjx.make("kick_ball")


def test_the_default_ball_hardly_bounces_and_a_lower_damping_ratio_bounces_more(env):
    default, softer = ball_bounce.rebound(env, 1.0, 2.0), ball_bounce.rebound(env, 0.5, 2.0)
    assert 0 <= default < 0.15  # MuJoCo's critically damped contact: nearly inelastic
    assert softer > default + 0.2


def test_bad_input_is_refused(env, capsys):
    with pytest.raises(ValueError, match="speed must be > 0 m/s, got 0"):
        ball_bounce.rebound(env, 1.0, 0.0)
    with pytest.raises(ValueError, match="dampratio must be > 0"):
        ball_bounce.rebound(env, -1.0, 1.0)
    with pytest.raises(SystemExit):
        ball_bounce.main(["--env-set", "no_such_field=1"])
    assert "no_such_field" in capsys.readouterr().err
