"""How many iterations MJX's constraint solver runs per physics step, per task and batch: what the solver loop as a
scan (`fixed_solver_loop`, envs_mjx/fixed_solver.py) pays for, since the scan always runs `opt.iterations`.

    python -m experiments.bench.solver_iterations [--tasks goal_task,kick_ball] [--batches 128] [--steps 50]

Random actions from the autoreset batch env, as experiments/bench/envs.py steps them. The solver's `while_loop` is
traced with a condition that reports, on every evaluation, which envs still iterate (a host callback in the loop,
so this is a count, never a timing). Under `vmap` the loop runs until the last env of the batch has converged:
its trip count is the batch's, and each env's own count is how many of those trips it was still active in. MJX
3.17 leaves `solver_niter` at 0 in the Data it returns, so the count cannot be read from the state. The counts do
not depend on the backend beyond rounding: a CPU run answers what a GPU's scan would do over again. Prints a table
last and writes solver_iterations_<cpu|gpu>.json (under $OUT if set, else experiments/results/).
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

import envs_mjx
from envs_mjx.fixed_solver import solver_while_loop
from experiments.bench.common import device_name, on_gpu, stamp, write_json

# What the condition's callbacks heard. One list for the process, not one per measurement: jax keeps the traces
# of functions jitted inside the env step, keyed by one env's shapes, so a second batch of the same task reuses
# the callbacks of the first trace.
HEARD: list[np.ndarray] = []


def _heard(c):
    HEARD.append(np.asarray(c).reshape(-1))
    return np.asarray(c)


def _counted_while_loop(cond_fun, body_fun, init_val):
    """jax.lax.while_loop whose condition reports every evaluation to HEARD."""

    def counted(val):
        c = cond_fun(val)
        # A callback whose result the loop uses (so that it stays in the program), handed the whole batch in one
        # call under vmap: jax.debug.callback would be called once per env, in no guaranteed order.
        return jax.pure_callback(_heard, jax.ShapeDtypeStruct(c.shape, c.dtype), c, vmap_method="expand_dims")

    return jax.lax.while_loop(counted, body_fun, init_val)


def measure(task: str, batch: int, steps: int) -> dict:
    env = envs_mjx.make(task, fixed_solver_loop=False)
    benv = envs_mjx.AutoResetBatchEnv(env, batch)

    def roll(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            return benv.step(s, a), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
    with solver_while_loop(_counted_while_loop):
        fn = jax.jit(roll).lower(state, jax.random.PRNGKey(1)).compile()
    HEARD.clear()
    jax.block_until_ready(fn(state, jax.random.PRNGKey(1)))
    solves = _distinct(_split_solves(HEARD, batch))
    physics_steps = steps * env.config.n_substeps
    if len(solves) != physics_steps:
        raise RuntimeError(f"{task}: {len(solves)} solves counted where {physics_steps} physics steps ran")
    trips = np.array([len(s) - 1 for s in solves])  # the last evaluation is the one that ends the loop
    if trips.max() > env.config.iterations:
        raise RuntimeError(f"{task}: a solve of {trips.max()} trips, past opt.iterations {env.config.iterations}")
    per_env = np.concatenate([np.sum(s[:-1], axis=0) for s in solves])
    return {"batch": batch, "env_steps": steps, "physics_steps": physics_steps,
            "max_iterations": env.config.iterations, "trips_mean": float(trips.mean()),
            "trips_histogram": np.bincount(trips, minlength=env.config.iterations + 1).tolist(),
            "per_env_mean": float(per_env.mean()),
            "per_env_histogram": np.bincount(per_env, minlength=env.config.iterations + 1).tolist()}


def _split_solves(evaluations: list[np.ndarray], batch: int) -> list[np.ndarray]:
    """The condition's evaluations, one solve at a time: a solve's first evaluation is its initial state's, and
    its last is the one where no env iterates any more (or the trip count reached opt.iterations: then every env
    is stopped by the count, which the condition itself checks)."""
    solves, current = [], []
    for c in evaluations:
        if c.size != batch:
            raise RuntimeError(f"a condition of {c.size} values where the batch is {batch}")
        current.append(c.astype(np.int64))
        if not c.any():
            solves.append(np.stack(current))
            current = []
    if current:
        raise RuntimeError("the last solve did not end")
    return solves


def _distinct(solves: list[np.ndarray]) -> list[np.ndarray]:
    """Each solve's evaluations of the condition, each once. vmap's rule for a loop whose condition is batched
    evaluates it in the loop's condition and again in its body, on the same carry, to select the envs still
    iterating (jax 0.10.2, CPU: c0, c0, c1, c1, ..., cN): where every solve of more than one evaluation reads so,
    the odd evaluations are dropped; one that does not says the rule evaluates once, and all are kept."""
    doubled = all(len(s) % 2 == 1 and np.array_equal(s[1::2], s[0:-1:2]) for s in solves if len(s) > 1)
    return [s[0::2] for s in solves] if doubled else solves


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default="goal_task,kick_ball")
    p.add_argument("--batches", default="128")
    p.add_argument("--steps", type=int, default=50, help="env steps of random actions per task and batch")
    args = p.parse_args(argv)
    tasks = [envs_mjx.canonical_name(t) for t in args.tasks.split(",")]
    batches = [int(b) for b in args.batches.split(",")]
    card = device_name()
    command = " ".join(["python -m experiments.bench.solver_iterations", *(sys.argv[1:] if argv is None else argv)])
    out = {"card": card, **stamp(), "command": command, "results": {}}
    for task in tasks:
        for b in batches:
            r = measure(task, b, args.steps)
            out["results"].setdefault(task, {})[str(b)] = r
            write_json(f"solver_iterations_{'gpu' if on_gpu() else 'cpu'}.json", out)  # after every row
    print(f"\nMJX solver iterations per physics step on {card} (random actions, {args.steps} env steps)")
    print(f"{'task':10s} {'batch':>6s} {'max':>4s} {'trips (batch)':>14s} {'per env':>8s}  trips histogram 0..max")
    for task, rows in out["results"].items():
        for b, r in rows.items():
            print(f"{task:10s} {b:>6s} {r['max_iterations']:4d} {r['trips_mean']:14.2f} {r['per_env_mean']:8.2f}  "
                  f"{r['trips_histogram']}")


if __name__ == "__main__":
    main()
