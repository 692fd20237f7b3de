"""Where a step's device time goes, kernel by kernel, from a profiler trace: our learner alone, our whole loop, and
brax's SAC trainer on the same settings, each normalised per update or per env step so that they read side by side.

    python -m experiments.bench.profile [--task pusher] [--what learner,loop,brax] [--algos sac,hidio]
                                        [--num-envs 2048] [--batch 2048] [--ratio 64] [--updates 64] [--set ...]

A jitted program runs once to warm, then once under `jax.profiler.trace(create_perfetto_trace=True)`; the trace's
device events (the GPU's kernels and copies; on a CPU, XLA's per-op events) are summed per op and per kind:
  span   first kernel start to last kernel end;   busy   the union of the kernels' intervals;
  idle   1 - busy / span: the device waiting on the host (launches, syncs), the figure that says whether a step is
         bound by its kernels or by how they are issued;
  kinds  gemm (cuBLAS, Triton and other matmuls), gather (gathers, dynamic slices, scatters), copy (memcpy, memset,
         copies), fusion (the rest: elementwise and reductions).
learner: `--updates` scanned updates of `agent.update` on a synthetic replay (experiments/bench/learner.py), per
update, with the loop bench's nets (brax's defaults, experiments/bench/loop.py NETS) as the other two use.
loop: one training chunk of experiments/bench/loop.py's config at `--ratio` (after a chunk of warm-up and
training), per env step. brax: brax's SAC trainer on the loop's settings, traced over one epoch between two of its
progress calls; its largest program (the training epoch) per env step, so that `loop` and `brax` compare directly.
Writes experiments/results/profile_{cpu,gpu}.json (one entry per task, what, algo, envs, batch and ratio).
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import sys
import tempfile

import jax

import envs_mjx
from experiments.bench import learner as learner_bench
from experiments.bench import loop as loop_bench
from experiments.bench.common import device_name, on_gpu, write_json
from hidio_jax.experiment import build
from hidio_jax.loop import run_updates
from hidio_jax.train import parse_sets

_CONTAINERS = re.compile(r"^(while|conditional|call|end:)")


def kind_of(name: str) -> str:
    n = name.lower()
    if any(s in n for s in ("gemm", "cublas", "cutlass", "matmul", "dot", "ynn", "sm90", "sm80", "xmma")):
        return "gemm"
    if any(s in n for s in ("gather", "dynamic-slice", "dynamic_slice", "scatter", "dynamic-update")):
        return "gather"
    if any(s in n for s in ("memcpy", "memset", "copy")):
        return "copy"
    return "fusion"


def load_trace(logdir: str) -> list[dict]:
    paths = glob.glob(os.path.join(logdir, "**", "*perfetto_trace.json.gz"), recursive=True)
    if not paths:
        raise FileNotFoundError(f"no perfetto trace under {logdir}")
    with gzip.open(max(paths, key=os.path.getmtime)) as f:
        data = json.load(f)
    return data["traceEvents"] if isinstance(data, dict) else data


def device_events(events: list[dict]) -> list[dict]:
    """The events that are device work: on a GPU, those of the processes named for a GPU device; without one
    (a CPU run), XLA's per-op events, less the ones that only contain others (while, conditional, call)."""
    names = {e["pid"]: e.get("args", {}).get("name", "") for e in events
             if e.get("ph") == "M" and e.get("name") == "process_name"}
    gpus = {pid for pid, n in names.items() if "GPU" in n or "gpu" in n}
    out = []
    for e in events:
        if e.get("ph") != "X" or "dur" not in e:
            continue
        if gpus:
            if e["pid"] in gpus:
                out.append(e)
        elif "hlo_op" in e.get("args", {}) and not _CONTAINERS.match(e.get("name", "")):
            out.append(e)
    return out


def _busy(intervals: list[tuple[float, float]]) -> float:
    total, end = 0.0, -float("inf")
    for a, b in sorted(intervals):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def summarise(events: list[dict], per: float, unit: str, top: int | None = 60, instructions: bool = False) -> dict:
    """Device time per `unit` (events / per): span, busy, idle share, kernels, by kind and the top ops.
    instructions: ops keyed by HLO instruction (fusion.123, not fusion), each with the first event's profiler
    arguments, to be read beside an HLO dump (XLA_FLAGS=--xla_dump_to=...) of the same program."""
    if not events:
        raise ValueError("the trace holds no device events (is the profiler's device tracer, CUPTI, present?)")
    iv = [(float(e["ts"]), float(e["ts"]) + float(e["dur"])) for e in events]
    span = max(b for _, b in iv) - min(a for a, _ in iv)
    busy = _busy(iv)
    kinds = collections.defaultdict(lambda: [0, 0.0])
    ops = collections.defaultdict(lambda: [0, 0.0, "", None])
    for e in events:
        name = e.get("name", "")
        op = e.get("args", {}).get("hlo_op") or name
        k = kind_of(f"{name} {op}")
        kinds[k][0] += 1
        kinds[k][1] += float(e["dur"])
        key = op if instructions else re.sub(r"\.\d+$", "", op)
        ops[key][0] += 1
        ops[key][1] += float(e["dur"])
        ops[key][2] = k
        if instructions and ops[key][3] is None:
            ops[key][3] = {a: str(v)[:300] for a, v in e.get("args", {}).items()}
    ranked = sorted(ops.items(), key=lambda kv: -kv[1][1])[:top]
    return {"unit": unit, "per": per, "span_us": span / per, "busy_us": busy / per, "idle_share": 1 - busy / span,
            "kernels": len(events) / per,
            "kinds": {k: {"us": v[1] / per, "kernels": v[0] / per} for k, v in sorted(kinds.items())},
            "top": [{"op": k, "kind": v[2], "us": v[1] / per, "kernels": v[0] / per, "mean_us": v[1] / v[0],
                     **({"args": v[3]} if instructions else {})} for k, v in ranked]}


def trace_call(fn, make_args) -> list[dict]:
    """Device events of one call of `fn(*make_args())` after a warm call (compile and first-run work excluded).
    Fresh arguments for each call, made before the trace starts: `fn` may donate them."""
    jax.block_until_ready(fn(*make_args()))
    args = make_args()
    jax.block_until_ready(args)
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d, create_perfetto_trace=True):
            jax.block_until_ready(fn(*args))
        return device_events(load_trace(d))


def profile_learner(task, algo, batch, updates, overrides) -> dict:
    exp, state = learner_bench.learner_setup(task, algo, batch, 1024, {**loop_bench.NETS, **overrides})

    def run(agent_state, replay, key):
        return run_updates(exp.agent, agent_state, replay, key, updates, exp.trainer.presample)

    args = (state.agent, state.replay, jax.random.PRNGKey(1))
    events = trace_call(jax.jit(run), lambda: args)
    return summarise(events, updates, "update")


def profile_loop(task, algo, num_envs, batch, ratio, overrides, instructions: bool = False) -> dict:
    cfg = loop_bench.loop_config(task, algo, num_envs, batch, ratio, 1 << 19, 8, overrides)
    trainer = build(cfg).trainer
    state, _ = trainer.chunk(trainer.init(jax.random.PRNGKey(0)))  # compile, warm-up, the first updates
    state, m = trainer.chunk(state)
    assert float(m["trained"][-1]) == 1.0, "the traced chunk must be training"
    steps = trainer.scan_iterations * cfg.loop.rollout_length * num_envs
    events = trace_call(lambda s: trainer.chunk(s)[0].env_steps,  # the chunk donates its state: a copy per call
                        lambda: (jax.tree_util.tree_map(lambda x: x.copy(), state),))
    return summarise(events, steps, "env step", top=None if instructions else 60, instructions=instructions)


def profile_brax(task, num_envs, batch, ratio, overrides) -> dict:
    from experiments.bench.sac_vs_brax import brax_sac

    updates, rollout = loop_bench.updates_and_rollout(ratio, num_envs, batch)
    if rollout != 1:
        raise ValueError(f"brax at ratio {ratio:g} needs {updates}/{rollout} updates per env step: not an integer")
    # A replay of 64 iterations and epochs of 96: the traced (second) epoch runs past the full point, where brax's
    # insert rolls the buffer, and is short enough for the trace to be read back in seconds (an epoch of 2^19
    # transitions held about 350 iterations of about 1,000 kernels each, and did not come back within 200 s).
    replay, epoch = 64 * num_envs, 96 * num_envs
    d = tempfile.mkdtemp()
    calls, steps = [], []

    def hook(n, _):  # the window between the 2nd and 3rd progress calls: one training epoch and its eval
        calls.append(n)
        if len(calls) == 2:
            jax.profiler.start_trace(d, create_perfetto_trace=True)
        elif len(calls) == 3:
            jax.profiler.stop_trace()
            steps.append(calls[2] - calls[1])

    ours = loop_bench.loop_config(task, "sac", num_envs, batch, ratio, replay, 8, overrides)
    brax_sac(task, num_envs, batch, updates, replay, 2 * num_envs, 3 * epoch, hook=hook,  # num_evals=4: 3 epochs
             normalize_observations=ours.sac.normalize_observations)
    if not steps:
        raise RuntimeError(f"brax made {len(calls)} progress calls; 3 are needed to trace an epoch")
    events = device_events(load_trace(d))
    by_module = collections.defaultdict(list)
    for e in events:
        by_module[e.get("args", {}).get("hlo_module", "?")].append(e)
    module, main = max(by_module.items(), key=lambda kv: sum(float(e["dur"]) for e in kv[1]))
    return {**summarise(main, steps[0], "env step"), "module": module, "env_steps": steps[0]}


def _line(label: str, s: dict) -> str:
    kinds = "  ".join(f"{k} {v['us']:7.1f}us/{v['kernels']:6.1f}" for k, v in s["kinds"].items())
    return (f"{label:18s} per {s['unit']:8s}: span {s['span_us']:8.1f} us  busy {s['busy_us']:8.1f} us  "
            f"idle {100 * s['idle_share']:4.1f}%  kernels {s['kernels']:7.1f}  | {kinds}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="pusher")
    p.add_argument("--what", default="learner,loop,brax")
    p.add_argument("--algos", default="sac,hidio")
    p.add_argument("--num-envs", type=int, default=2048)
    p.add_argument("--batch", type=int, default=2048)
    p.add_argument("--ratio", type=float, default=64.0, help="replay ratio of `loop` and `brax`")
    p.add_argument("--updates", type=int, default=64, help="updates scanned in the traced learner call")
    p.add_argument("--top", type=int, default=12, help="ops listed per profile")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config overrides")
    p.add_argument("--instructions", action="store_true",
                   help="loop: every op by HLO instruction with its profiler arguments, not the top ops by kind of "
                        "fusion (rows keyed .../instructions)")
    args = p.parse_args(argv)
    task = envs_mjx.canonical_name(args.task)
    overrides = parse_sets(args.set, "--set")
    whats = args.what.split(",")
    bad = sorted(set(whats) - {"learner", "loop", "brax"})
    if bad:
        raise SystemExit(f"--what: unknown {bad}; valid: learner, loop, brax")
    card, tag = device_name(), "gpu" if on_gpu() else "cpu"
    command = " ".join(["python -m experiments.bench.profile", *(sys.argv[1:] if argv is None else argv)])
    out = loop_bench.merged(f"profile_{tag}.json", card)
    runs = [(w, a) for w in whats if w != "brax" for a in args.algos.split(",")]
    runs += [("brax", "brax_sac")] if "brax" in whats else []
    shown = []
    for what, algo in runs:
        if what == "learner":
            s = profile_learner(task, algo, args.batch, args.updates, overrides)
        elif what == "loop":
            s = profile_loop(task, algo, args.num_envs, args.batch, args.ratio, overrides, args.instructions)
        else:
            s = profile_brax(task, args.num_envs, args.batch, args.ratio, overrides)
        key = f"{task}/{what}/{algo}/{args.num_envs}envs/batch{args.batch}" + (
            "" if what == "learner" else f"/ratio{args.ratio:g}") + ("/instructions" if args.instructions else "")
        out["rows"][key] = {**s, "command": command, "overrides": {k: str(v) for k, v in overrides.items()}}
        write_json(f"profile_{tag}.json", out)
        shown.append((f"{what} {algo}", s))
        print(_line(f"{what} {algo}", s), flush=True)
    for label, s in shown:
        print(f"\n{label} on {card}, top ops per {s['unit']}:")
        for t in s["top"][:args.top]:
            print(f"  {t['op'][:60]:60s} {t['kind']:6s} {t['us']:8.2f} us  {t['kernels']:6.2f} x  "
                  f"{t['mean_us']:7.2f} us each")
    print()
    for label, s in shown:
        print(_line(label, s))


if __name__ == "__main__":
    main()
