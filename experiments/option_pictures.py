"""Option pictures, as in the paper's figures 5, 9 and 10: what each option does when held for a whole episode.

    python -m experiments.option_pictures --ckpt runs/x [--options 8] [--seed 0] [--out f.png]

Restores a HIDIO checkpoint's policy, holds each of `options` options (uniform in [-1, 1]^D) fixed for one
episode from one shared start, the worker deterministic,
and plots the top-down path of what the task moves (end effector; the puck and the scoop; the robot; the robot
and the ball), one colour per option. Writes the PNG and a JSON of the paths next to it. `option_paths` also
returns the raw rollout (observations, actions, positions) for checks.
"""

from __future__ import annotations

import json
import os
import sys

import jax
import numpy as np

from hidio_jax import checkpoint as ckpt
from hidio_jax.eval_checkpoint import load_policy
from hidio_jax.evaluate import make_option_rollout

# What to draw per task: (label, "body" or "site", name), the first drawn solid, the others dashed.
TRACKED = {
    "reacher": [("end effector", "site", "ee")],
    "pusher": [("puck", "body", "object"), ("scoop", "site", "scoop")],
    "goal_task": [("robot", "body", "robot")],
    "kick_ball": [("ball", "body", "ball"), ("robot", "body", "robot")],
}
# The diff-drive arena (walls at x = -5.7 and y = +-5.7, none on +x) with a margin: what leaves it through the
# open side can roll on for tens of metres, which would shrink the arena to a corner of the picture.
VIEW = {"goal_task": (-6.2, 6.2), "kick_ball": (-6.2, 6.2)}


def option_paths(path: str, n: int, seed: int = 0, run: int | None = None) -> dict:
    meta, cfg, env, agent, state = load_policy(path, run)
    if cfg.algo != "hidio":
        raise ckpt.CheckpointError(f"option pictures need a HIDIO checkpoint; {meta['dir']} is {cfg.algo!r}")
    k_opt, k_env = jax.random.split(jax.random.PRNGKey(seed))
    rollout = make_option_rollout(env, agent, n, same_start=True)
    options = jax.random.uniform(k_opt, (n, cfg.hidio.option_dim), minval=-1.0, maxval=1.0)
    out = jax.device_get(rollout(state, options, k_env))
    done = np.asarray(out["done"])
    # Positions are [T + 1]: the start, then after each step; an episode that ends at step t ends at index t + 1.
    ends = [int(np.argmax(done[:, i])) + 1 if done[:, i].any() else done.shape[0] for i in range(n)]
    paths = {}
    for label, kind, name in TRACKED[cfg.env]:
        idx = (env.body_id(name) if kind == "body" else env.site_id(name))
        pos = np.asarray(out["xpos" if kind == "body" else "site_xpos"])[:, :, idx, :2]
        paths[label] = [pos[: ends[i] + 1, i].tolist() for i in range(n)]
    return {"env": cfg.env, "checkpoint": f"{meta['dir']}/{meta['step']}", "env_steps": meta["env_steps"],
            "options": np.asarray(options).tolist(), "paths": paths, "rollout": out}


def plot(result: dict, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 6))
    colours = plt.cm.tab10(np.linspace(0, 1, max(10, len(result["options"]))))
    for j, paths in enumerate(result["paths"].values()):
        for i, p in enumerate(paths):
            p = np.asarray(p)
            ax.plot(p[:, 0], p[:, 1], "-" if j == 0 else "--", color=colours[i % len(colours)], lw=1.5 if j == 0 else 1,
                    label=f"option {i}" if j == 0 else None)
            ax.plot(p[0, 0], p[0, 1], "o", color="k", ms=3)
            ax.plot(p[-1, 0], p[-1, 1], "x" if j == 0 else ".", color=colours[i % len(colours)])
    ax.set_title(f"{result['env']} at {result['env_steps']} env steps: {len(result['options'])} uniform options,\n"
                 f"each held one episode from one start; solid: {list(result['paths'])[0]}"
                 + (f", dashed: {', '.join(list(result['paths'])[1:])}" if len(result["paths"]) > 1 else ""),
                 fontsize=9)
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
    view = VIEW.get(result["env"])
    if view is not None:
        ax.set(xlim=view, ylim=view)
        ends = {label: sum(1 for p in paths if max(abs(p[-1][0]), abs(p[-1][1])) > view[1])
                for label, paths in result["paths"].items()}
        left = ", ".join(f"{label} {k}" for label, k in ends.items() if k)
        if left:
            ax.text(0.01, 0.01, f"ending outside this view: {left}", transform=ax.transAxes, fontsize=7)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    args = ckpt.checkpoint_cli("python -m experiments.option_pictures", __doc__, "options", 8,
                               "PNG path (default <run>/options.png)", argv)
    result = ckpt.or_exit(option_paths, args.ckpt, args.options, args.seed, args.run_index)
    run_dir = ckpt.run_dir_of(result["checkpoint"])
    out = args.out or os.path.join(run_dir, "options.png")
    plot(result, out)
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump({k: v for k, v in result.items() if k != "rollout"}, f)
    print(f"wrote {out} ({args.options} options, {result['env']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
