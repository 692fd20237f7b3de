"""A run's short last chunk (hidio_jax/loop.py for_steps_left), compiled ahead on a thread (compile_ahead) while the
full chunks run: the run it gives is the run compiled at its end, and the call at the end traces nothing."""

import jax
import numpy as np

from hidio_jax import config as config_lib
from hidio_jax.experiment import build
from hidio_jax.loop import TRACE_COUNTS, compile_ahead, finish_ahead, for_steps_left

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
