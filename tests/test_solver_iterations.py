"""experiments/bench/solver_iterations.py: the solver condition's evaluations, as a host callback hears them, read
back as solves and their trip counts (the bench itself runs MJX; here only its reading of what it heard)."""

import numpy as np
import pytest

from experiments.bench.solver_iterations import _distinct, _split_solves


def _evals(rows):
    return [np.array(r, bool) for r in rows]


def test_each_solve_ends_at_the_evaluation_where_no_env_iterates():
    heard = _evals([[1, 1], [1, 0], [0, 0], [0, 0], [0, 1], [0, 0]])
    solves = _split_solves(heard, 2)
    assert [len(s) for s in solves] == [3, 1, 2]  # 2 trips, 0 (nothing to solve), 1
    assert [int(s[:-1].sum()) for s in solves] == [3, 0, 1]  # iterations summed over the envs
    with pytest.raises(RuntimeError, match="did not end"):
        _split_solves(heard[:2], 2)
    with pytest.raises(RuntimeError, match="a condition of 3 values where the batch is 2"):
        _split_solves(_evals([[1, 1, 0]]), 2)


def test_a_condition_heard_twice_per_trip_is_read_once_and_only_then():
    # vmap's rule evaluates a batched condition in the loop's condition and again in its body: c0, c0, c1, c1, c2.
    doubled = _split_solves(_evals([[1, 1], [1, 1], [1, 0], [1, 0], [0, 0], [0, 0], [0, 1], [0, 1], [0, 0]]), 2)
    assert [len(s) for s in _distinct(doubled)] == [3, 1, 2]
    # A solve of two evaluations cannot be doubled: all are kept, in every solve.
    single = _split_solves(_evals([[1, 1], [1, 1], [0, 0], [1, 0], [0, 0]]), 2)
    assert [len(s) for s in _distinct(single)] == [3, 2]
