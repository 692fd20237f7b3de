"""The sweep against running its runs one by one: wall time on the same machine, same runs, same steps.

    python -m experiments.bench.sweep_cpu [--env reacher] [--features all six] [--k 1,3,5] [--seeds 1]
                                          [--steps 10000] [--set KEY=VALUE ...]

Both sides go through the user-facing entry points, compile included: the sweep is `experiments.sweep.run_sweep`
over every combination (one program), the baseline is `hidio_jax.train.run` for each combination in turn (one
program each), with the same config, evaluation schedule (after the first chunk and at the end) and no
checkpoints. Prints a table and writes experiments/results/sweep_bench_{cpu,gpu}.json.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import envs_mjx  # noqa: F401  (sets MJX's CPU flag before jax creates a backend)
from experiments import sweep
from experiments.bench.common import device_name, on_gpu, stamp, write_json
from hidio_jax import features as feats
from hidio_jax.loop import TRACE_COUNTS
from hidio_jax.train import parse_sets
from hidio_jax.train import run as train_run

SMALL = {"loop.num_envs": 16, "loop.rollout_length": 25, "loop.updates_per_iteration": 10, "sac.batch_size": 256,
         "loop.warmup_steps": 2000, "loop.iterations_per_call": 5, "loop.eval_episodes": 20,
         "loop.checkpoint_every": 0}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="reacher")
    p.add_argument("--features", default=",".join(feats.FEATURES))
    p.add_argument("--k", default="1,3,5")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    args = p.parse_args(argv)
    overrides = {**SMALL, "loop.eval_every": args.steps, **parse_sets(args.set, "--set")}
    cfgs = sweep.grid(args.env, sweep._csv(args.features), sweep._csv(args.k, int), ["hard"],
                      list(range(args.seeds)), args.steps, overrides)
    out = {"card": device_name(), **stamp(), "env": cfgs[0].env, "runs": len(cfgs), "env_steps_per_run": args.steps,
           "overrides": {k: str(v) for k, v in overrides.items()}, "replay_ratio": cfgs[0].replay_ratio,
           "cores": os.cpu_count(),
           "command": " ".join(["python -m experiments.bench.sweep_cpu", *(sys.argv[1:] if argv is None else argv)])}
    name = f"sweep_bench_{'gpu' if on_gpu() else 'cpu'}.json"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = sweep.run_sweep(cfgs, os.path.join(tmp, "sweep"), progress=False)
        out["sweep_s"] = time.perf_counter() - t0
        out["sweep_compiles"] = summary["compiles"]
        out["sweep_first_chunk_s"] = summary["first_chunk_s"]
        print(f"sweep: {len(cfgs)} runs in {out['sweep_s']:.0f}s, {summary['compiles']} compile", flush=True)
        write_json(name, out)
        per_run, before = [], TRACE_COUNTS["chunk"]
        for i, cfg in enumerate(cfgs):
            t0 = time.perf_counter()
            train_run(cfg, os.path.join(tmp, f"alone_{i}"), progress=False, tensorboard=False)
            per_run.append(time.perf_counter() - t0)
            print(f"alone {i + 1}/{len(cfgs)}: {per_run[-1]:.0f}s", flush=True)
        out["one_by_one_s"] = sum(per_run)
        out["one_by_one_per_run_s"] = per_run
        out["one_by_one_compiles"] = TRACE_COUNTS["chunk"] - before
    out["speedup"] = out["one_by_one_s"] / out["sweep_s"]
    write_json(name, out)
    print(f"\n{len(cfgs)} HIDIO runs of {args.steps} env steps on {cfgs[0].env}, {out['card']}, "
          f"{out['cores']} cores")
    print(f"{'way':14s} {'wall s':>8s} {'compiles':>9s}")
    print(f"{'sweep':14s} {out['sweep_s']:8.0f} {out['sweep_compiles']:9d}")
    print(f"{'one by one':14s} {out['one_by_one_s']:8.0f} {out['one_by_one_compiles']:9d}")
    print(f"speed-up: {out['speedup']:.2f}x")


if __name__ == "__main__":
    main()
