"""Where a reproduction group's chunk stalls: restores the group's latest checkpoint and trains on one iteration
at a time, each timed and blocked on, its rollout run alone first, printing the state's non-finite leaves and
largest magnitudes. A stalled iteration leaves its number as the last line (run it under `timeout -s ABRT` with
`python -X faulthandler` for the stack).
  python -X faulthandler scripts/stall_probe.py --task kick_ball --method sac --seeds 3 --out runs/kb_sac \
      --steps 48000
"""

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments.reproduce.driver import BUDGET, METHODS, method_config
from hidio_jax import checkpoint as ckpt
from hidio_jax.batched import BatchedRuns


def leaf_report(tree, label: str, top: int = 6) -> None:
    rows = []
    for path, x in jax.tree_util.tree_flatten_with_path(tree)[0]:
        if not hasattr(x, "dtype") or not jnp.issubdtype(x.dtype, jnp.floating) or x.size == 0:
            continue
        a = np.asarray(x)
        finite = np.abs(a[np.isfinite(a)])
        rows.append((a.size - finite.size, float(finite.max()) if finite.size else float("nan"),
                     jax.tree_util.keystr(path)))
    bad = [r for r in rows if r[0]]
    print(f"  {label}: {len(rows)} float leaves, {len(bad)} with non-finite values", flush=True)
    for n, m, p in bad[:top]:
        print(f"    NONFINITE {n} in {p} (max finite |x| {m:.3g})", flush=True)
    for _, m, p in sorted((r for r in rows if r[0] == 0), key=lambda r: -r[1])[:top]:
        print(f"    max |x| {m:.3g} {p}", flush=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="kick_ball")
    p.add_argument("--method", default="sac", choices=list(METHODS))
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--out", required=True, help="the reproduction's --out")
    p.add_argument("--steps", type=int, required=True,
                   help="env steps per run to probe past the checkpoint (kb_stall.sh cannot know which checkpoint "
                        "the run before it stopped at)")
    p.add_argument("--report-every", type=int, default=5, help="iterations between full state reports")
    args = p.parse_args()
    if args.steps <= 0:
        p.error(f"--steps must be > 0, got {args.steps}")
    cfgs = [method_config(args.task, args.method, s, BUDGET[args.task], {}) for s in range(args.seeds)]
    runs = BatchedRuns.build(cfgs)
    state, meta = ckpt.restore(os.path.join(args.out, METHODS[args.method][0]), runs.init(), cfgs[0],
                               runs=[c.to_dict() for c in cfgs])
    print(f"restored {meta['dir']}/{meta['step']}; device {jax.devices()[0].device_kind}", flush=True)
    until = int(state.env_steps[0]) + args.steps
    trainer = runs.trainer

    def rollout(ts):  # the rollout of Trainer.iteration(ts), from the same agent state and key
        _, k_roll, _, agent_state = trainer.iteration_inputs(ts)
        return trainer.rollout(ts, agent_state, k_roll)

    roll, one = jax.jit(jax.vmap(rollout)), jax.jit(jax.vmap(trainer.iteration))
    i = 0
    while int(state.env_steps[0]) < until:
        if i % args.report_every == 0:
            leaf_report(state.agent, f"iteration {i} agent")
            leaf_report(state.env_state, f"iteration {i} env state")
        t0 = time.perf_counter()
        print(f"iteration {i} at {int(state.env_steps[0])} env steps: rollout", flush=True)
        jax.block_until_ready(roll(state))
        t1 = time.perf_counter()
        print(f"iteration {i}: rollout {t1 - t0:.2f}s; iteration", flush=True)
        new, metrics = jax.block_until_ready(one(state))
        t2 = time.perf_counter()
        m = jax.device_get(metrics)
        keys = [k for k in ("critic_loss", "actor_loss", "alpha", "q_mean", "entropy") if k in m]
        print(f"iteration {i}: iteration {t2 - t1:.2f}s; " + ", ".join(
            f"{k} " + " ".join(f"{v:.4g}" for v in np.ravel(m[k])) for k in keys), flush=True)
        state, i = new, i + 1
    leaf_report(state.agent, f"iteration {i} agent")
    print(f"no stall up to {int(state.env_steps[0])} env steps", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
