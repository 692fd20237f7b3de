"""Learning curves of several methods from their runs' metrics.jsonl: eval success and return against env steps,
mean and std over the seeds of each method (the paper's Figure 4).

    python -m experiments.curves --out curve.png --title pusher \\
        hidio=runs/a/metrics.jsonl sac=runs/b/metrics.jsonl,runs/c/metrics.jsonl

A method's seeds are averaged at the eval points they share (runs of one config evaluate at the same env steps).
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from hidio_jax.run_log import eval_points, read_records


def load_evals(path: str) -> list[dict]:
    """The eval records of one run, one per env-step count (a resumed run that re-logs a step keeps the last)."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such metrics file: {path}")
    return eval_points(read_records(path))


def method_curve(paths: list[str]) -> dict:
    """Mean and std over seeds at the eval points every seed has."""
    runs = [load_evals(p) for p in paths]
    steps = sorted(set.intersection(*({r["env_steps"] for r in run} for run in runs)))
    if not steps:
        raise ValueError(f"runs {paths} share no eval point")
    out = {"env_steps": steps, "seeds": len(paths)}
    for key in ("eval_success_rate", "eval_return_mean"):
        v = np.array([[next(r[key] for r in run if r["env_steps"] == s) for s in steps] for run in runs])
        out[key] = {"mean": v.mean(0).tolist(), "std": v.std(0).tolist()}
    return out


def plot(curves: dict[str, dict], path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for i, (label, c) in enumerate(curves.items()):
        x = np.asarray(c["env_steps"]) / 1e6
        for ax, key in zip(axes, ("eval_success_rate", "eval_return_mean"), strict=True):
            m, s = np.asarray(c[key]["mean"]), np.asarray(c[key]["std"])
            ax.plot(x, m, marker="o", ms=3, color=f"C{i}", label=f"{label} ({c['seeds']} seed{'s' * (c['seeds'] > 1)})")
            ax.fill_between(x, m - s, m + s, color=f"C{i}", alpha=0.2)
    axes[0].set(xlabel="env steps (M)", ylabel="success rate (deterministic eval)", ylim=(-0.02, 1.02))
    axes[1].set(xlabel="env steps (M)", ylabel="episode return")
    fig.suptitle(title)  # once for both panels: a variant's name is too long to repeat over each
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path + ".tmp.png", dpi=110)
    plt.close(fig)
    os.replace(path + ".tmp.png", path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="the PNG to write; the curves go beside it as .json")
    p.add_argument("--title", default="")
    p.add_argument("methods", nargs="+", metavar="LABEL=METRICS[,METRICS...]")
    args = p.parse_args(argv)
    curves = {}
    for spec in args.methods:
        label, sep, paths = spec.partition("=")
        if not sep or not paths:
            p.error(f"{spec!r}: expected LABEL=metrics.jsonl[,metrics.jsonl...]")
        missing = [q for q in paths.split(",") if not os.path.isfile(q)]
        if missing:
            p.error(f"{label}: no such metrics file: {', '.join(missing)}")
        curves[label] = method_curve(paths.split(","))
    plot(curves, args.out, args.title)
    with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
        json.dump(curves, f, indent=1)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
