"""MJX's constraint solver with a static trip count, so that a GPU never waits on the host inside a physics step.

mjx's `solve` iterates with `lax.while_loop` until it converges or reaches `opt.iterations`. XLA runs a while
loop whose trip count it cannot infer by copying the predicate to the host and blocking, on every iteration: on a
GPU that is a host round trip per solver iteration per substep, and the launch queue drains at each one. MJX's
own line search already runs as a scan of `opt.ls_iterations` steps whose converged ones are no-ops
(`solver._while_loop_scan`); inside `fixed_iterations()` the outer solve runs the same way, `opt.iterations`
steps. Its condition still stops a converged env (the step becomes a no-op), so the result is the same
(tests/test_fixed_solver.py) and the loop's trip count is static.

How: while `mjx.step` or `mjx.forward` is traced, mjx's solver module sees a `jax` whose `lax.while_loop` is the
bounded one; nothing else does. mujoco-mjx is pinned (pyproject.toml), and the test checks that the traced env
step holds no `while` at all, so a release that moved the loop would fail it rather than quietly sync again.
"""

from __future__ import annotations

import contextlib
import threading

import jax
from mujoco.mjx._src import solver as _solver


class _SolverLax:
    """jax.lax as mjx's solver module sees it inside solver_while_loop: its while_loop is `while_loop`."""

    def __init__(self, while_loop):
        self.while_loop = while_loop

    def __getattr__(self, name):
        return getattr(jax.lax, name)


class _SolverJax:
    def __init__(self, while_loop):
        self.lax = _SolverLax(while_loop)

    def __getattr__(self, name):
        return getattr(jax, name)


# Held while a trace sees the swapped loop, so that two such traces on two threads (hidio_jax/loop.py compiles a
# run's last chunk on one) never restore the module out of order and leave the swap in place.
_TRACING = threading.RLock()


@contextlib.contextmanager
def solver_while_loop(while_loop):
    """Within: mjx's solver traces its loop with `while_loop(cond_fun, body_fun, init_val)` instead of
    jax.lax.while_loop (here a bounded scan; experiments/bench/solver_iterations.py a loop that counts)."""
    with _TRACING:
        saved = _solver.jax
        _solver.jax = _SolverJax(while_loop)
        try:
            yield
        finally:
            _solver.jax = saved


def fixed_iterations(max_iter: int):
    """Within: mjx's solver loop is a scan of `max_iter` (the model's opt.iterations) steps, not a while loop."""
    return solver_while_loop(lambda cond_fun, body_fun, init_val:
                             _solver._while_loop_scan(cond_fun, body_fun, init_val, max_iter))
