"""Several processes (hosts) through jax.distributed, on this machine (tests/multihost_check.py, in the
background): `python -m hidio_jax.train --distributed` as two processes of one CPU device each against one process
of two devices, cut and resumed from the checkpoint the two processes wrote together. Every logged metric and eval
is the same, bit for bit (the same global program over the same 2-device mesh), and only process 0 writes the run's
files."""

import pytest

from tests.conftest import background_findings


@pytest.fixture(scope="module")
def findings(request):
    return background_findings(request.config, "tests/test_multihost.py")


def test_two_processes_train_and_resume_as_one_process_of_two_devices(findings):
    two, one = findings["two"], findings["one"]
    assert [r["env_steps"] for r in one] == [256, 512]
    assert two == one  # one record per chunk: process 1 wrote none
    assert "eval_success_rate" in two[-1] and two[-1]["critic_loss"] > 0
    assert findings["p1_resumed"] and findings["checkpoints"] == ["256", "512"]
