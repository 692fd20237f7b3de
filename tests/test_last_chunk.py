"""A run's short last chunk (hidio_jax/runner.py for_steps_left), compiled ahead on a thread (compile_ahead) while the
full chunks run: the run it gives is the run compiled at its end, and the call at the end traces nothing. And the
time limit's grace (TimeLimit): a run that can end within it does, instead of leaving a few chunks to a resume."""

import dataclasses
import json
import os
import time

import jax
import numpy as np
import pytest

from hidio_jax import config as config_lib
from hidio_jax.experiment import build
from hidio_jax.loop import TRACE_COUNTS
from hidio_jax.runner import TimeLimit, compile_ahead, finish_ahead, for_steps_left, may_finish

# 4 envs x 2 steps per iteration, 3 iterations per chunk: 56 env steps are 7 iterations, two chunks and one of 1.
TINY = {"loop.num_envs": 4, "loop.rollout_length": 2, "loop.updates_per_iteration": 1, "loop.warmup_steps": 8,
        "loop.replay_size": 4 * 16, "loop.iterations_per_call": 3, "loop.total_steps": 56, "loop.eval_every": 0,
        "loop.checkpoint_every": 0, "sac.batch_size": 8, "sac.hidden": (8,)}


def _run(trainer, cfg, ahead: bool):
    """The run to total_steps as train.run drives it, with or without the compile ahead; its final state and
    the traces of the training chunk made on this thread at the call of the short one."""
    spi, cache = cfg.loop.env_steps_per_iteration, {}
    state = trainer.init(jax.random.PRNGKey(3))
    steps, started, traced_at_end = 0, False, None
    while steps < cfg.loop.total_steps:
        runner = for_steps_left(trainer, cfg.loop.total_steps - steps, spi, cache)
        before = TRACE_COUNTS["chunk"]
        state, _ = runner.chunk(state)
        if runner is not trainer:
            traced_at_end = TRACE_COUNTS["chunk"] - before
        steps = int(state.env_steps)
        if ahead and steps < cfg.loop.total_steps:
            started |= compile_ahead(trainer, state, cfg.loop.total_steps - steps, spi, cache)
    finish_ahead(cache)
    return state, started, traced_at_end, cache


def test_the_short_last_chunk_compiled_ahead_gives_the_same_run_and_traces_nothing_at_the_end():
    cfg = config_lib.experiment_config("point_mass", "sac", TINY)
    trainer = build(cfg).trainer
    plain, started, traced, _ = _run(trainer, cfg, ahead=False)
    assert not started and traced == 1  # without it, the end traces (and compiles) the short chunk
    ahead, started, traced, cache = _run(trainer, cfg, ahead=True)
    assert started and traced == 0, cache.get("ahead")  # compiled on the thread, used at the end
    assert int(ahead.env_steps) == int(plain.env_steps) == 56 and int(ahead.iterations) == 7
    for a, b in zip(jax.tree_util.tree_leaves(ahead.agent), jax.tree_util.tree_leaves(plain.agent), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_nothing_is_compiled_ahead_where_the_run_ends_on_a_whole_chunk_or_stops_first():
    cfg = config_lib.experiment_config("point_mass", "sac", TINY)
    trainer = build(cfg).trainer
    state = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    spi = cfg.loop.env_steps_per_iteration
    assert not compile_ahead(trainer, state, 6 * spi, spi, {})  # two whole chunks left
    assert not compile_ahead(trainer, state, 2 * spi, spi, {})  # the short chunk is the next call anyway
    # 4 iterations left at 8 env steps/s: 4 s, past a time limit 3 s away; within one 5 s away it would start
    assert not compile_ahead(trainer, state, 4 * spi, spi, {}, seconds_left=3.0, steps_per_s=spi)
    assert not compile_ahead(trainer, state, 4 * spi, spi, {"ahead": {}}, seconds_left=5.0, steps_per_s=spi)


def test_may_finish_only_where_the_rest_fits_and_waits_on_no_compile():
    trainer = build(config_lib.experiment_config("point_mass", "sac", TINY)).trainer
    spi = TINY["loop.num_envs"] * TINY["loop.rollout_length"]
    # Two whole chunks left: nothing to compile, so the time alone decides.
    assert may_finish(trainer, 6 * spi, spi, {}, seconds_needed=2.0, seconds_allowed=2.5)
    assert not may_finish(trainer, 6 * spi, spi, {}, seconds_needed=3.0, seconds_allowed=2.5)
    # A chunk and a short one of 1 iteration left: only once that one is compiled ahead, not while it compiles.
    assert not may_finish(trainer, 4 * spi, spi, {}, 1.0, 10.0)
    assert not may_finish(trainer, 4 * spi, spi, {"ahead": {"left": 1, "thread": None}}, 1.0, 10.0)
    assert not may_finish(trainer, 4 * spi, spi, {"ahead": {"left": 2, "compiled": object()}}, 1.0, 10.0)
    assert may_finish(trainer, 4 * spi, spi, {"ahead": {"left": 1, "compiled": object()}}, 1.0, 10.0)


def test_a_time_limit_stops_a_run_unless_it_can_end_within_the_grace(capsys):
    trainer = build(config_lib.experiment_config("point_mass", "sac", TINY)).trainer
    spi = TINY["loop.num_envs"] * TINY["loop.rollout_length"]
    now = time.perf_counter()
    assert not TimeLimit(None, now).reached(trainer, 6 * spi, spi, {}, spi, 0.0) and TimeLimit(None, now).left() is None
    assert not TimeLimit(100.0, now).reached(trainer, 600 * spi, spi, {}, spi, 0.0)  # not yet
    assert TimeLimit(1.0, now - 2.0).reached(trainer, 6 * spi, spi, {}, spi, 0.0)  # past it, no grace
    # 6 iterations at one a second and a 1 s evaluation: 7 s, where the grace leaves about 9.
    late = TimeLimit(1.0, now - 2.0, grace_s=10.0)
    assert 8.0 < late.left() <= 9.0
    assert not late.reached(trainer, 6 * spi, spi, {}, spi, 1.0) and late.going_on
    assert not late.reached(trainer, 3 * spi, spi, {}, spi, 1.0)
    assert capsys.readouterr().out.count("going on to the end, within its 10s grace") == 1  # said once
    assert TimeLimit(1.0, now - 2.0, grace_s=10.0).reached(trainer, 6 * spi, spi, {}, spi, 3.0)  # 9 s: too long


def test_train_and_the_batched_runs_finish_within_the_grace_and_stop_without_it(tmp_path, capsys):
    """48 env steps are two whole chunks: a limit of 0 s stops after the first, with a grace the run ends."""
    from experiments.sweep import train_batched
    from hidio_jax.train import run

    cfg = config_lib.experiment_config("point_mass", "sac", {**TINY, "loop.total_steps": 48})
    for grace, steps in ((0.0, 24), (600.0, 48)):
        run(cfg, str(tmp_path / f"run{grace:g}"), progress=False, tensorboard=False, time_limit_s=0.0,
            finish_grace_s=grace)
        logged = [json.loads(line)["env_steps"] for line in open(tmp_path / f"run{grace:g}" / "metrics.jsonl")]
        assert logged[-1] == steps
        seed1 = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, seed=1))
        out = train_batched([cfg, seed1], ["a", "b"], str(tmp_path / f"b{grace:g}"), progress=False,
                            time_limit_s=0.0, finish_grace_s=grace)
        assert (out["finished"], out["env_steps"]) == (grace > 0, steps)
    assert capsys.readouterr().out.count("going on to the end") == 2


@pytest.mark.parametrize("argv, msg", [(["--time-limit", "60", "--finish-grace", "-1"], "got -1"),
                                       (["--time-limit", "60", "--finish-grace", "nan"], "got nan"),
                                       (["--finish-grace", "15"], "--finish-grace 15 needs a --time-limit")])
def test_a_bad_finish_grace_is_refused_before_anything_trains(tmp_path, capsys, argv, msg):
    from experiments.reproduce import driver
    from hidio_jax import train

    with pytest.raises(SystemExit):
        train.main(["--env", "point_mass", "--run", str(tmp_path / "run"), *argv])
    assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        driver.main("reacher", ["--out", str(tmp_path / "repro"), *argv])
    assert msg in capsys.readouterr().err
    assert not os.listdir(tmp_path)
