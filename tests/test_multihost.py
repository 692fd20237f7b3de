"""Several processes (hosts) through jax.distributed, on this machine (tests/multihost_check.py, in the
background): `python -m hidio_jax.train --distributed` as two processes of one CPU device each against one process
of two devices that runs straight through, cut and resumed from the checkpoint the two processes wrote together.
Every logged metric and eval is the same, bit for bit (the same global program over the same 2-device mesh), and
only process 0 writes the run's files. Two processes that reach their first collective 40 s apart still compute it
together."""

import pytest

from tests.conftest import background_findings

# Eight processes of `python -m hidio_jax.train` and its kin: about 2.2 CPU-minutes, a long run.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def findings(request):
    return background_findings(request.config, "tests/test_multihost.py")


def test_two_processes_train_and_resume_as_one_process_of_two_devices(findings):
    two, one = findings["two"], findings["one"]
    assert [r["env_steps"] for r in one] == [256, 512]
    assert two == one  # one record per chunk: process 1 wrote none
    assert "eval_success_rate" in two[-1] and two[-1]["critic_loss"] > 0
    assert findings["p1_resumed"] and findings["checkpoints"] == ["256", "512"]


def test_processes_that_reach_their_first_collective_late_meet_first(findings):
    # the second process LATE_S behind: without parallel.meet_processes the first fails after 30 s (Gloo's set-up)
    assert [r["psum"] for r in findings["late"]] == [3.0, 3.0]


def test_a_mesh_that_leaves_a_process_out_is_refused(findings):
    for r in findings["late"]:
        assert "loop.devices=1" in r["refused"] and "valid: 2" in r["refused"]
