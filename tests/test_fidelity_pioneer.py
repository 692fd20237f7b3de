"""A small version of experiments/fidelity/pioneer.py: our KickBall robot and ball against the wheeled reference
(C MuJoCo at 2.5 ms, built from the SDFs' numbers, so it needs no reference files). The bounds are the benchmark's;
the random-action statistics over 200 steps need more sequences than a test affords and are the benchmark's alone."""

import pytest

from experiments.fidelity import pioneer
from hidio_jax.evaluate import binomial_ci


@pytest.fixture(scope="module")
def robot():
    checks, extra = pioneer.robot_checks(sequences=8, long_sequences=0)
    return {c.quantity: c for c in checks}, extra


def test_the_robot_follows_the_wheeled_reference(robot):
    checks, extra = robot
    for name in ("position error after 1 s, median", "position error after 5 s, median",
                 "full-forward speed at 1 s", "spin in place, yaw turned in 1 s"):
        c = checks[name]
        assert c.passed, c.row()
    # The check can fail: a robot without the camera link's inertia turns 3.7 times as far in a second's spin. The
    # reference drops it here, so that our side runs the program compiled above (another model of ours is another
    # compile of MJX's physics: half a minute on 2 cores).
    light, _ = pioneer.robot_checks(sequences=8, long_sequences=0, camera=False)
    assert not {c.quantity: c for c in light}["spin in place, yaw turned in 1 s"].passed


def test_the_ball_bounces_and_is_kicked_as_in_the_reference():
    for ours, ref in ((pioneer.bounce(2.0, reference=False), pioneer.bounce(2.0)),
                      (pioneer.kick(1.5, reference=False), pioneer.kick(1.5))):
        assert abs(ours / ref - 1) <= 0.25, (ours, ref)
    assert 0.5 <= pioneer.bounce(2.0) <= 0.7  # the reference's own restitution, the SDF's 0.6 give or take


def test_the_success_interval_is_wilsons():
    lo, hi = binomial_ci(5, 300)
    assert lo < 5 / 300 < hi and lo == pytest.approx(0.00714, abs=1e-4) and hi == pytest.approx(0.0384, abs=1e-4)
