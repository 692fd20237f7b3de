"""Data parallel training (hidio_jax/parallel.py) on 4 host devices, in a subprocess (the device count is fixed
when XLA starts): the same global batch gives the same update on 1 and on 4 devices (params within 1e-6, float
rounding of the averaged gradient), the devices hold the same params and different envs after training, and a
4-device HIDIO run cut and resumed from its checkpoint gives the metrics of the unbroken run, bit for bit, and a
batched group of runs spread one per device trains as it does on one device, and its checkpoint, saved from 4
devices, evaluates in this process of one (those three with RUN_SLOW=1: long runs). Also: bad device settings
are refused before anything runs."""

import os

import jax
import numpy as np
import pytest

from hidio_jax import config as config_lib
from hidio_jax import parallel
from tests.conftest import background_dir, background_findings


@pytest.fixture(scope="module")
def findings(request):
    return background_findings(request.config, "tests/test_multidevice.py")


def test_same_global_batch_same_update_on_1_and_4_devices(findings):
    f = findings["learner"]
    assert f["moved"] > 1e-3  # the update did something to compare
    assert f["param_max_abs_diff"] < 1e-6 and f["loss_max_abs_diff"] < 1e-5


def test_devices_agree_on_params_and_split_the_envs(findings):
    f = findings["replicas"]
    assert f["params_agree"] and f["trained"] == 1.0
    assert f["env_shards"] == [2, 2, 2, 2] and f["envs_differ"]
    assert f["env_steps"] == 2 * 3 * 8 * 8 and f["local_batch"] == 8


def test_a_chunk_on_the_mesh_compiles_once(findings):
    # jit hands zero-size leaves back replicated: without declared out_shardings the second chunk compiled again
    assert findings["replicas"]["chunk_programs"] == 1


@pytest.mark.slow
def test_four_device_hidio_run_resumes_bit_for_bit(findings):
    f = findings["training"]
    assert f["devices"] == 4 and f["steps"] == [128, 256, 384] and f["trained"]
    assert f["same_metrics"]


@pytest.mark.slow
def test_runs_spread_over_four_devices_train_as_on_one(findings):
    """A batched group spread one run per device (cut and resumed from its sharded checkpoint) against the same
    group on one device: every logged metric and eval within 1e-5 relative (vmapping 1 run instead of 4 only
    changes the float rounding of the batched kernels: up to 4e-6 was seen)."""
    f = findings["spread"]
    assert f["finished"] and f["records"] == 2 and f["keys_match"]
    assert f["max_rel_diff"] < 1e-5


@pytest.mark.slow
def test_a_group_saved_from_four_devices_evaluates_on_one(findings, request):
    """What `make eval` does with a GPU's checkpoint on a CPU: a run of the spread group, whose checkpoint holds
    its arrays' placement on 4 devices, restored where those devices are not (this process has one). Its policy is
    the one the group trained on one device made (within float rounding, as above)."""
    from hidio_jax.eval_checkpoint import load_policy

    out = background_dir(request.config, "tests/test_multidevice.py")
    policies = {}
    for where in ("one", "spread"):
        _, _, _, agent, state = load_policy(os.path.join(out, where), 2)
        policies[where] = jax.tree_util.tree_leaves(agent.policy_params(state))
    assert all(x.devices() == {jax.devices()[0]} for x in policies["spread"])
    for a, b in zip(policies["one"], policies["spread"], strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)


def test_bad_device_settings_are_refused():
    with pytest.raises(ValueError, match="does not split over loop.devices=4"):
        config_lib.experiment_config("reacher", "sac", {"loop.devices": 4, "loop.num_envs": 6}).validate()
    with pytest.raises(ValueError, match="sac.batch_size=30 does not split"):
        config_lib.experiment_config("reacher", "sac", {"loop.devices": 4, "loop.num_envs": 8,
                                                        "sac.batch_size": 30}).validate()
    with pytest.raises(ValueError, match="devices must be > 0"):
        config_lib.experiment_config("reacher", "sac", {"loop.devices": 0}).validate()
    with pytest.raises(ValueError, match=r"sees 1 device\(s\).*valid: 1..1"):
        parallel.make_mesh(2)
    from hidio_jax.batched import BatchedRuns

    with pytest.raises(ValueError, match="spread over devices by run, not split by env; loop.devices=4"):
        BatchedRuns.build([config_lib.experiment_config("reacher", "hidio", {"loop.devices": 4, "loop.num_envs": 8})])
    with pytest.raises(ValueError, match=r"3 runs do not spread evenly over devices=2: use a divisor of 3"):
        BatchedRuns.build([config_lib.experiment_config("reacher", "sac", {"loop.seed": s}) for s in range(3)], 2)
