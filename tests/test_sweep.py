"""The sweep: runs that differ in feature, K, hard/soft, pre-training and seed train in one compiled program, and
each gives the results it gives when trained alone with the same seed.

Tolerance: the same keys and the same data flow, so the only differences are float rounding from padded shapes
and batched kernels (zero-padded inputs and weights add exact zeros, but XLA may sum in another order). Over the
few updates here every logged metric and eval return agrees to rtol 1e-4 (atol 1e-4); seen: about 1e-7
relative. Longer runs drift further apart, as any two float orders of an RL run do.
"""

import json
import os

import numpy as np
import pytest

from experiments import sweep
from hidio_jax import config as config_lib
from hidio_jax.batched import BatchedRuns, shared_config
from hidio_jax.train import run as train_run

TINY = {"loop.num_envs": 4, "loop.rollout_length": 5, "loop.updates_per_iteration": 2, "loop.warmup_steps": 20,
        "loop.replay_size": 4 * 30, "loop.iterations_per_call": 3, "loop.eval_every": 60, "loop.eval_episodes": 3,
        "loop.checkpoint_every": 0, "sac.batch_size": 16, "sac.hidden": (16,), "hidio.worker_hidden": (16,),
        "hidio.worker_embed": 8, "hidio.discriminator_hidden": (8,)}
STEPS = 120  # two chunks of 60 env steps; the replay (30 rows per env) wraps, the option ring too for K = 1
# (feature, K, shortsighted, seed, pre-training steps): every axis differs between some pair. The last run
# pre-trains to 40 env steps, inside the first chunk: the switch is a value, so the chunk still compiles once;
# the others share its clock at 0, which must be HIDIO's joint training exactly (the run trained alone).
COMBOS = [("state_concat", 1, "soft", 1, 0), ("action_concat", 3, "hard", 0, 0), ("state_action", 2, "hard", 0, 40)]
# Trained alone too: the shortest K (padded to 3 slots, a K-sized feature padded) on CI; the longest K with
# RUN_SLOW=1 (each run alone costs its own compile, about 80 s on 2 cores).
ALONE = [COMBOS[0], pytest.param(COMBOS[1], marks=pytest.mark.slow)]


def _cfgs():
    return [config_lib.experiment_config("point_mass", "hidio", {
            **TINY, "loop.total_steps": STEPS, "hidio.feature": f, "hidio.option_length": k,
            "hidio.shortsighted": s, "loop.seed": seed, "hidio.pretrain_steps": pre}) for f, k, s, seed, pre in COMBOS]


def _records(path):
    with open(path) as f:
        return [json.loads(line) for line in f]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("sweep"))
    summary = sweep.run_sweep(_cfgs(), out, progress=False)
    return out, summary


def test_the_sweep_compiles_once_and_writes_its_files(swept):
    out, summary = swept
    assert summary["compiles"] == 1
    assert summary["runs"] == len(COMBOS) and summary["env_steps_per_run"] == STEPS
    for name in ("summary.json", "summary.md", "sweep.png"):
        assert os.path.getsize(os.path.join(out, name)) > 0
    rows = {(r["feature"], r["K"], r["shortsighted"], r["pretrain_steps"]): r for r in summary["combinations"]}
    assert set(rows) == {(f, k, s, pre) for f, k, s, _, pre in COMBOS}
    for f, k, s, seed, pre in COMBOS:
        recs = _records(os.path.join(out, "runs", sweep.run_name(f, k, s, seed, pre), "metrics.jsonl"))
        assert [r["env_steps"] for r in recs] == [60, 120]
        assert all("eval_return_mean" in r for r in recs)
        # The summary's final return is the run's last eval (one seed per combination here).
        assert rows[(f, k, s, pre)]["final_return"]["mean"] == pytest.approx(recs[-1]["eval_return_mean"])
    with open(os.path.join(out, "summary.md")) as f:
        table = f.read()
    assert "| state_concat | 1 | soft | - | 1 |" in table and "| state_action | 2 | hard | 40 | 1 |" in table
    assert sweep.run_name("state_action", 2, "hard", 0, 40) == "state_action_K2_hard_pre40_s0"


@pytest.mark.parametrize("combo", ALONE, ids=["K1_soft", "K3_hard"])
def test_a_swept_run_equals_the_run_trained_alone(swept, combo, tmp_path):
    out, _ = swept
    f, k, s, seed, _ = combo
    cfg = config_lib.experiment_config("point_mass", "hidio", {
        **TINY, "loop.total_steps": STEPS, "hidio.feature": f, "hidio.option_length": k, "hidio.shortsighted": s,
        "loop.seed": seed})
    train_run(cfg, str(tmp_path), progress=False, tensorboard=False)
    alone = _records(os.path.join(str(tmp_path), "metrics.jsonl"))
    batched = _records(os.path.join(out, "runs", sweep.run_name(f, k, s, seed), "metrics.jsonl"))
    assert len(alone) == len(batched) == 2
    compared = 0
    for a, b in zip(alone, batched, strict=True):
        for key, value in a.items():
            timing = key in ("wall_s", "total_wall_s", "env_steps_per_s", "iterations")
            if timing or not isinstance(value, (int, float)):
                continue
            assert b[key] == pytest.approx(value, rel=1e-4, abs=1e-4), key
            compared += 1
        assert a["eval_success_ci"] == b["eval_success_ci"]
    assert compared > 30


def test_runs_that_differ_in_a_shape_are_refused():
    a = config_lib.experiment_config("reacher", "hidio", TINY)
    b = config_lib.experiment_config("reacher", "hidio", {**TINY, "sac.batch_size": 32})
    with pytest.raises(ValueError, match=r"differ in sac.batch_size: \['16', '32'\]"):
        BatchedRuns.build([a, b])
    assert "loop.seed" not in shared_config([a])


@pytest.mark.parametrize("kwargs,match", [
    (dict(features=["state", "nope"]), "unknown discriminator feature 'nope'.*state_action"),
    (dict(ks=[0, 3]), "K must be >= 1, got 0"),
    (dict(shortsighted=["hard", "medium"]), "shortsighted must be one of.*'medium'"),
    (dict(ks=[7]), r"largest K \(7\) exceeds loop.rollout_length \(5\)"),
    (dict(seeds=[]), "at least one"),
    (dict(pretrain=[0.0, 1.0]), r"pre-training fraction must be in \[0, 1\).*got 1.0"),
])
def test_bad_sweep_values_are_named(kwargs, match):
    args = dict(env="reacher", features=["state"], ks=[1], shortsighted=["hard"], seeds=[0], steps=STEPS,
                overrides=TINY)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        sweep.grid(**args)


def test_the_sweep_cli_rejects_bad_input_before_any_work(capsys, tmp_path):
    assert sweep.main(["--env", "reacher", "--k", "1,x", "--steps", "100", "--out", str(tmp_path)]) == 2
    assert "--k must be comma-separated integers, got '1,x'" in capsys.readouterr().err
    assert sweep.main(["--env", "reachr", "--steps", "100", "--out", str(tmp_path)]) == 2
    assert "reachr" in capsys.readouterr().err
    assert sweep.main(["--env", "reacher", "--pretrain", "0,1/x", "--steps", "100", "--out", str(tmp_path)]) == 2
    assert "--pretrain must be comma-separated fractions (0.125 or 1/8), got '0,1/x'" in capsys.readouterr().err
    assert not os.listdir(tmp_path)
    np.testing.assert_equal(sweep._csv("1, 3,5", int), [1, 3, 5])
