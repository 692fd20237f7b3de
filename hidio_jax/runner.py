"""The host side of training: the Python loop around the jitted chunks, which train.py and the sweep share.

`run_chunks` calls a program's chunk (a Trainer's, hidio_jax/loop.py, or a BatchedRuns', hidio_jax/batched.py)
until the runs reach their budget or a command's time limit, evaluating every loop.eval_every env steps and
checkpointing every loop.checkpoint_every, and hands each chunk's host-side metrics to the caller's `report` (a
run's log, a sweep's per-run logs, a progress bar). Nothing here runs on the device but the calls it makes: the
policy of when to evaluate, save, stop, and which chunk length to run (for_steps_left: a run ends on its budget,
not a chunk past it; compile_ahead: that last short chunk compiles while the full ones run).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from hidio_jax.evaluate import eval_summary
from hidio_jax.loop import TASK_PREFIX


@dataclasses.dataclass(frozen=True)
class Chunk:
    """What one chunk's call gave the host: its metrics (on the host, stacked per iteration; with a run axis for a
    group), its evaluation if one was due (host arrays, else None), and where the runs stand."""

    state: Any
    metrics: dict
    evals: dict | None
    env_steps: int  # per run, after the chunk
    steps_before: int
    seconds: float  # the chunk's own call
    eval_seconds: float  # the latest evaluation's (the first one's includes its compile)
    env_steps_per_s: float  # per run, over the chunk's call


def chunk_record(metrics: dict, evals: dict | None, c: Chunk, eval_episodes: int, wall_s: float,
                 wall_before_s: float) -> tuple[dict, dict | None]:
    """One run's metrics.jsonl record of a chunk (its metrics and evals, on the host, sliced to the run) and its
    evaluation's summary (None where none was due). total_wall_s adds the commands before this one."""
    record = summarize(metrics)
    record.update(env_steps=c.env_steps, env_steps_per_s=c.env_steps_per_s, wall_s=wall_s,
                  total_wall_s=wall_before_s + wall_s)
    ev = None if evals is None else eval_summary(evals, eval_episodes)
    if ev is not None:
        record.update({f"eval_{k}": v for k, v in ev.items()})
    return record, ev


def env_steps_of(state) -> int:
    """A state's env steps per run (a group's runs advance together)."""
    return int(np.ravel(jax.device_get(state.env_steps))[0])


def run_chunks(program, state, loop, report: Callable[[Chunk], None], evaluate: Callable | None = None,
               save: Callable | None = None, limit: TimeLimit | None = None):
    """Train `state` with `program`'s chunks to loop.total_steps -> (state, env steps per run).

    evaluate(state, env_steps) -> device metrics, every loop.eval_every env steps and at the end (None: never);
    save(env_steps, state, stopping), every loop.checkpoint_every env steps, at the end and where the limit stops
    the run (stopping: True there, so that the caller may keep the replay); report(Chunk) after every chunk, its
    evaluation in it, before the save. `limit` (TimeLimit): stop after the first chunk that ends past it."""
    limit = limit or TimeLimit(None, time.perf_counter())
    total, per_iteration = loop.total_steps, loop.env_steps_per_iteration
    steps = env_steps_of(state)
    every = loop.eval_every if evaluate is not None else 0
    next_eval = None if not every else (0 if steps == 0 else (steps // every + 1) * every)
    save_every = loop.checkpoint_every if save is not None else 0
    next_save = (steps // save_every + 1) * save_every if save_every else None
    short, eval_s = {}, 0.0
    try:
        while steps < total:
            t0 = time.perf_counter()
            state, metrics = for_steps_left(program, total - steps, per_iteration, short).chunk(state)
            new_steps = env_steps_of(state)
            dt = time.perf_counter() - t0
            done = new_steps >= total
            evals = None
            if next_eval is not None and (new_steps >= next_eval or done):
                t_eval = time.perf_counter()
                evals = jax.device_get(evaluate(state, new_steps))
                eval_s = time.perf_counter() - t_eval
                next_eval = (new_steps // every + 1) * every
            rate = (new_steps - steps) / dt
            stopping = not done and limit.reached(program, total - new_steps, per_iteration, short, rate, eval_s)
            report(Chunk(state, jax.device_get(metrics), evals, new_steps, steps, dt, eval_s, rate))
            if next_save is not None and (new_steps >= next_save or done or stopping):
                save(new_steps, state, stopping)
                next_save = (new_steps // save_every + 1) * save_every
            if not done and not stopping:
                compile_ahead(program, state, total - new_steps, per_iteration, short, limit.left(), rate)
            steps = new_steps
            if stopping:
                break
    finally:
        finish_ahead(short)
    return state, steps


def for_steps_left(program, steps_left: int, steps_per_iteration: int, cache: dict):
    """`program` (a Trainer, or a BatchedRuns over one), or, where fewer iterations are left than its chunk scans,
    the same with a chunk of just those: a run ends at its total_steps, not up to a chunk past it. The short one
    is compiled once per length (kept in `cache`), at a run's end, or ahead of it on a thread (compile_ahead); a
    chunk's iterations draw their keys from the state, so the run is the one that a single chunk length would give."""
    trainer = getattr(program, "trainer", program)
    left = max(1, -(-steps_left // steps_per_iteration))
    if left >= trainer.scan_iterations:
        return program
    if left not in cache:
        cache[left] = _shortened(program, left)
    ahead = cache.get(_AHEAD)
    if ahead is not None and ahead["left"] == left and "thread" in ahead:
        ahead.pop("thread").join()  # the compile started ahead: wait for the rest of it rather than start another
        if "compiled" in ahead:
            object.__setattr__(cache[left], "chunk", _prefer(ahead.pop("compiled"), cache[left].chunk))
    return cache[left]


def _shortened(program, iterations: int):
    """`program` (a Trainer, or a BatchedRuns over one) with a chunk of `iterations`: a program of its own."""
    trainer = getattr(program, "trainer", program)
    short = dataclasses.replace(trainer, scan_iterations=iterations)
    return short if program is trainer else dataclasses.replace(program, trainer=short)


_AHEAD = "ahead"  # for_steps_left's cache: the short chunk being compiled ahead ({"left", "thread", "compiled"})


def compile_ahead(program, state, steps_left: int, steps_per_iteration: int, cache: dict,
                  seconds_left: float | None = None, steps_per_s: float | None = None) -> bool:
    """Start compiling, on a thread of its own, the short chunk that a run with `steps_left` env steps to go will
    end with (for_steps_left), so that its compile overlaps the full chunks before it instead of stalling the
    run's end: on a GPU 27-31 s of a reproduction group's 7-10 minutes, nearly all of its last chunk. `state`
    gives the call's shapes and placements. Once per run (per cache); nothing where the run ends on a whole
    chunk, where the short one is the next call anyway, or on a mesh (its chunk is built at its first call).
    Where a run's steps per iteration vary (action repeat counts the steps an env really made), the length
    guessed here may not be the one needed: the run then compiles that one at its end, as without this.
    With `seconds_left` (to a time limit, its grace included: TimeLimit.left), only where the run would reach its
    end within it at `steps_per_s`: a command that stops first would compile for a later one, and wait for the
    compile before it exits.
    Returns whether a compile started; finish_ahead(cache) waits for it."""
    trainer = getattr(program, "trainer", program)
    left = -(-steps_left // steps_per_iteration)
    last = left % trainer.scan_iterations
    if _AHEAD in cache or last == 0 or left < trainer.scan_iterations or trainer.mesh is not None:
        return False
    if seconds_left is not None and not (steps_per_s and steps_left / steps_per_s < seconds_left):
        return False
    short = cache[last] = _shortened(program, last)
    spec = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding), state)
    ahead = {"left": last}

    def work():
        try:
            ahead["compiled"] = short.chunk.lower(spec).compile()
        except Exception as e:  # noqa: BLE001  the run compiles it at its end instead, as without this
            ahead["error"] = repr(e)

    ahead["thread"] = threading.Thread(target=work, name=f"compile-last-chunk-{last}", daemon=True)
    cache[_AHEAD] = ahead
    ahead["thread"].start()
    return True


def may_finish(program, steps_left: int, steps_per_iteration: int, cache: dict, seconds_needed: float,
               seconds_allowed: float) -> bool:
    """Whether a run that has reached its time limit should rather go on to its end: the rest takes
    `seconds_needed` (its chunks at the measured rate, and the final evaluation), no more than `seconds_allowed`,
    and waits on no compile, because it ends on whole chunks or its short chunk has been compiled ahead
    (compile_ahead, which plans for the limit and its grace; a compile still running would take up to half a
    minute more, so that run stops, as without a grace)."""
    if seconds_needed > seconds_allowed:
        return False
    trainer = getattr(program, "trainer", program)
    last = -(-steps_left // steps_per_iteration) % trainer.scan_iterations
    ahead = cache.get(_AHEAD)
    return last == 0 or (ahead is not None and ahead["left"] == last and "compiled" in ahead)


@dataclasses.dataclass
class TimeLimit:
    """A command's wall-clock limit for a training loop: `seconds` (None: none) counted from `start` (a
    time.perf_counter() value), and a grace of `grace_s` past it in which a run that can finish does (may_finish).
    A stop costs the next command its start, its restore of the replay and its compile (a minute or more on a GPU)
    and a checkpoint holding the replay; a run that finishes pays neither (a group that stopped a few thousand env
    steps short of its budget lost its machine before the next command came)."""

    seconds: float | None
    start: float
    grace_s: float = 0.0
    going_on: bool = False

    def left(self) -> float | None:
        """Seconds to the end of the grace (what compile_ahead may plan for), None without a limit."""
        return None if self.seconds is None else self.seconds + self.grace_s - (time.perf_counter() - self.start)

    def reached(self, program, steps_left: int, steps_per_iteration: int, cache: dict, steps_per_s: float,
                eval_s: float) -> bool:
        """Whether the run stops here, after a chunk (and its evaluation) with `steps_left` env steps to go at
        `steps_per_s`, `eval_s` the time of its latest evaluation (the final one's estimate)."""
        if self.seconds is None or time.perf_counter() - self.start < self.seconds:
            return False
        if steps_left > 0 and steps_per_s > 0 and may_finish(program, steps_left, steps_per_iteration, cache,
                                                             steps_left / steps_per_s + eval_s, self.left()):
            if not self.going_on:
                print(f"time limit ({self.seconds:.0f}s) reached with {steps_left} env steps to go; going on to the "
                      f"end, within its {self.grace_s:.0f}s grace", flush=True)
                self.going_on = True
            return False
        return True


def finish_ahead(cache: dict) -> None:
    """Wait for a compile that compile_ahead started and the run did not use (it stopped first, or needed
    another length): the process must not exit under a thread still inside XLA."""
    ahead = cache.get(_AHEAD)
    if ahead is not None and "thread" in ahead:
        ahead.pop("thread").join()


def _prefer(compiled, jitted):
    """The executable compiled ahead, or, for a call whose arguments it was not compiled for (their placement
    changed), the jitted function. A compiled executable checks its arguments before it runs (and donates)."""

    def call(state):
        try:
            return compiled(state)
        except (TypeError, ValueError):
            return jitted(state)

    return call


def summarize(metrics: dict) -> dict:
    """Python-side aggregate of one chunk's stacked per-iteration metrics (floats, JSON-ready): episode means of
    the finished episodes, per-transition means of the task's terms (task_*, every iteration, warm-up included),
    and the learners' metrics averaged over the iterations that trained."""
    m = jax.device_get(metrics)
    episodes = float(m["episodes"].sum())
    out = {"episodes": episodes, "env_steps_chunk": float(m["env_steps"].sum())}
    if episodes > 0:
        out["train_return"] = float(m["return_sum"].sum() / episodes)
        out["train_success"] = float(m["success_sum"].sum() / episodes)
    transitions = float(m["transitions"].sum())
    trained = m["trained"] > 0
    for k, v in m.items():
        if k in ("episodes", "return_sum", "success_sum", "env_steps", "trained", "transitions"):
            continue
        if k.startswith(TASK_PREFIX):
            out[k] = float(v.sum() / transitions)
        elif trained.any():
            out[k] = float(v[trained].mean())
    return out
