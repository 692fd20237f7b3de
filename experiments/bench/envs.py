"""Env throughput: env steps/s of each task through AutoResetBatchEnv, jit(scan(step)) with random actions.

    python -m experiments.bench.envs [--tasks reacher,pusher] [--batches 1,256,4096] [--steps 200] [--solver-loops]
        [--env-set KEY=VALUE ...]

CPU default batches 1, 256, 4096; GPU 4096, 16384, 65536. Writes experiments/results/envs_{cpu,gpu}.json
({"card": ..., "<task>": {"<batch>": env_steps_per_s}}) and envs_{cpu,gpu}_detail.json (compile times,
physics steps/s, settings), then prints a table. `--solver-loops` also times each task and batch with the solver
loop as a scan (`fixed_solver_loop=True`; envs_mjx/fixed_solver.py), and with the scan and the autoreset drawing
resets on every step (`reset_every_step`: no conditional, so no host sync in the step at all), in the same
command: the detail JSON gets their figures and their ratios to the default step (the arms' default is the scan:
for them the other row is MJX's own loop, `mjx_solver_loop`). `--env-set` measures a variant of each task (for
example `iterations=3`), in rows keyed `task[KEY=VALUE]` beside the default's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

import envs_mjx
from experiments.bench.common import RESULTS, device_name, on_gpu, stamp, variant_key, write_json
from hidio_jax import config as config_lib
from hidio_jax.train import parse_sets


def measure(name: str, batch: int, steps: int, reset_every_step: bool = False, **env_overrides) -> dict:
    env = envs_mjx.make(name, **env_overrides)
    benv = envs_mjx.AutoResetBatchEnv(env, batch, reset_every_step=reset_every_step)

    def roll(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            s = benv.step(s, a)
            return s, s.reward.mean()

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
    t0 = time.perf_counter()
    fn = jax.jit(roll, donate_argnums=0).lower(state, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t0
    state, r = fn(state, jax.random.PRNGKey(1))  # warm-up: first-call overheads stay out of the figure
    jax.block_until_ready(r)
    t0 = time.perf_counter()
    state, r = fn(state, jax.random.PRNGKey(2))
    jax.block_until_ready(r)
    wall = time.perf_counter() - t0
    sps = batch * steps / wall
    return {
        "env_steps_per_s": sps,
        "physics_steps_per_s": sps * env.config.n_substeps,
        "compile_s": compile_s,
        "wall_s": wall,
        "steps": steps,
        "substeps": env.config.n_substeps,
        "timestep": env.config.timestep,
        "integrator": env.config.integrator,
        "iterations": env.config.iterations,
        "ls_iterations": env.config.ls_iterations,
    }


def _load(name: str, default: dict) -> dict:
    path = os.path.join(RESULTS, name)
    if not os.path.exists(path):
        return default
    with open(path) as f:
        old = json.load(f)
    if old.get("card") != default["card"]:
        raise SystemExit(f"--merge: {path} was measured on {old.get('card')!r}, not {default['card']!r}")
    return old


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default=",".join(envs_mjx.NAMES))
    p.add_argument("--batches", default=None, help="comma-separated; default by platform")
    p.add_argument("--steps", type=int, default=200, help="env steps per measured call (2 arm episodes)")
    p.add_argument("--solver-loops", action="store_true",
                   help="also time the solver loop as a scan, and that with resets drawn every step")
    p.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE",
                   help="task config fields for every measurement, e.g. iterations=3; rows are keyed task[KEY=VALUE]")
    p.add_argument("--merge", action="store_true",
                   help="update the committed results JSON with these tasks/batches, not replace it")
    args = p.parse_args(argv)
    gpu = on_gpu()
    batches = [int(b) for b in (args.batches or ("4096,16384,65536" if gpu else "1,256,4096")).split(",")]
    tasks = [envs_mjx.canonical_name(t) for t in args.tasks.split(",")]
    card = device_name()
    command = " ".join(["python -m experiments.bench.envs", *(sys.argv[1:] if argv is None else argv)])
    headline, detail = {"card": card}, {"card": card, **stamp(), "command": command, "results": {}}
    tag = "gpu" if gpu else "cpu"
    if args.merge:
        headline, detail = _load(f"envs_{tag}.json", headline), _load(f"envs_{tag}_detail.json", detail)
        detail.update(stamp())
        detail["command"] = f"{detail.get('command', '')}; then {command}"
    rows = []
    try:  # every task's variant is checked before anything is measured
        variants = {t: config_lib.typed_env_overrides(t, parse_sets(args.env_set, "--env-set")) for t in tasks}
    except ValueError as e:
        p.error(str(e))
    for task in tasks:
        ov = variants[task]
        key = variant_key(task, ov, {})
        headline.setdefault(key, {})
        detail["results"].setdefault(key, {})
        for b in batches:
            r = measure(task, b, args.steps, **ov)
            ratio = ""
            if args.solver_loops:  # the loop that is not the task's default, beside it (the arms' is the scan)
                if envs_mjx.make(task, **ov).config.fixed_solver_loop:
                    scan, own = dict(r), measure(task, b, args.steps, **{**ov, "fixed_solver_loop": False})
                    r["mjx_solver_loop"] = own
                else:
                    scan, own = measure(task, b, args.steps, **{**ov, "fixed_solver_loop": True}), r
                r["scan_solver_loop"] = scan
                r["scan_over_while"] = scan["env_steps_per_s"] / own["env_steps_per_s"]
                r["no_host_sync"] = free = measure(task, b, args.steps, reset_every_step=True,
                                                   **{**ov, "fixed_solver_loop": True})
                r["no_host_sync_over_default"] = free["env_steps_per_s"] / r["env_steps_per_s"]
                ratio = (f"  solver loop as a scan {scan['env_steps_per_s']:12,.0f} ({r['scan_over_while']:.3f}x)"
                         f"  + reset every step {free['env_steps_per_s']:12,.0f} "
                         f"({r['no_host_sync_over_default']:.3f}x)")
            headline[key][str(b)] = round(r["env_steps_per_s"])
            detail["results"][key][str(b)] = r
            rows.append((key, b, r["env_steps_per_s"], r["physics_steps_per_s"], r["compile_s"]))
            print(f"{key:10s} batch {b:6d}: {r['env_steps_per_s']:12,.0f} env steps/s  compile {r['compile_s']:.1f}s"
                  f"{ratio}", flush=True)
            # Written after every measurement, so a run cut short still leaves what it measured.
            write_json(f"envs_{tag}.json", headline)
            write_json(f"envs_{tag}_detail.json", detail)
    print(f"\nEnv throughput on {card} (random actions, autoreset, {args.steps} steps per call)")
    print(f"{'task':10s} {'batch':>7s} {'env steps/s':>14s} {'physics steps/s':>16s} {'compile s':>10s}")
    for task, b, sps, pps, c in rows:
        print(f"{task:10s} {b:7d} {sps:14,.0f} {pps:16,.0f} {c:10.1f}")


if __name__ == "__main__":
    main()
