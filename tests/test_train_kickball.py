"""`make train ENV=kickball` end to end with HIDIO's defaults (state_action, K = 3), at a tiny budget.

Marked slow: KickBall's model compiles for about 2 minutes on 2 cores (training step and evaluator). The
session that built it ran it by hand (see the issue notes); RUN_SLOW=1 includes it."""

import json
import subprocess

import pytest


@pytest.mark.slow
def test_make_train_kickball_small(tmp_path):
    run = tmp_path / "kb"
    r = subprocess.run(
        ["make", "train", "ENV=kickball", "STEPS=1600", f"RUN={run}", "NUM_ENVS=8",
         "ARGS=--no-progress --set loop.rollout_length=20 --set loop.updates_per_iteration=4 "
         "--set sac.batch_size=32 --set loop.warmup_steps=320 --set loop.log_every=320 "
         "--set loop.eval_episodes=4 --set loop.replay_size=4000"],
        capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert records[-1]["env_steps"] >= 1600
    trained = [r for r in records if "disc_loss" in r]
    assert trained and all(r["option_switches"] > 0 for r in trained)
    assert json.loads((run / "config.json").read_text())["hidio"]["feature"] == "state_action"
