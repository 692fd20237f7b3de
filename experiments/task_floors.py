"""Each task's floor and ceiling: the success rate of uniformly random actions, of zero actions, and of the scripted
controller (envs_mjx/scripted.py, which reads the physics state), over fresh episodes, scored as the evaluation
scores a policy (hidio_jax/evaluate.py: each slot's first episode, the task's success on the step it ended).
Where a learned policy sits between them says more than its rate alone; a high random rate would mean a task
is easier than it looks.

    python -m experiments.task_floors [--tasks goal_task,kick_ball] [--episodes 512]

Writes experiments/results/task_floors.json and prints a table.
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp

import envs_mjx
from envs_mjx.scripted import POLICIES
from experiments.bench.common import stamp, write_json
from hidio_jax.evaluate import binomial_ci, first_episodes

POLICY_NAMES = ("random", "zero", "scripted")


def score(name: str, policy: str, episodes: int, key: jax.Array) -> dict:
    """Success, length and return of the first episode of `episodes` slots under `policy`."""
    if policy not in POLICY_NAMES:
        raise ValueError(f"unknown policy {policy!r}; valid: {list(POLICY_NAMES)}")
    env = envs_mjx.make(name)
    benv = envs_mjx.AutoResetBatchEnv(env, episodes)
    scripted = POLICIES[name]

    def act(s, carry, k):
        if policy == "random":
            return jax.random.uniform(k, (episodes, env.action_size), minval=-1.0, maxval=1.0), carry
        if policy == "zero":
            return jnp.zeros((episodes, env.action_size), jnp.float32), carry
        return jax.vmap(lambda st: scripted(env, st))(s), carry

    def run(key):
        return first_episodes(benv, act, lambda carry, *_: carry, None, key, env.episode_length)

    seen, succ, length, ret = jax.device_get(jax.jit(run)(key))
    n_success = float(succ.sum())
    return {"episodes": episodes, "finished": float(seen.mean()), "success_rate": n_success / episodes,
            "success_ci": list(binomial_ci(n_success, episodes)), "return_mean": float(ret.mean()),
            "episode_length_mean": float(length.mean()),
            "steps_to_success_mean": float(length[succ > 0].mean()) if n_success else None}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default=",".join(envs_mjx.NAMES))
    p.add_argument("--episodes", type=int, default=512)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    tasks = [envs_mjx.canonical_name(t) for t in args.tasks.split(",")]
    command = " ".join(["python -m experiments.task_floors", *(sys.argv[1:] if argv is None else argv)])
    out = {**stamp(), "command": command, "results": {}}
    for task in tasks:
        out["results"][task] = {}
        for i, policy in enumerate(POLICY_NAMES):
            r = score(task, policy, args.episodes, jax.random.PRNGKey(1000 * args.seed + i))
            out["results"][task][policy] = r
            print(f"{task:10s} {policy:9s} success {r['success_rate']:.3f}", flush=True)
    path = write_json("task_floors.json", out)
    print(f"\nSuccess of fixed policies over {args.episodes} fresh episodes per task ({path})")
    print(f"{'task':10s} {'policy':9s} {'success':>8s} {'95% CI':>15s} {'return':>8s} {'length':>7s} "
          f"{'steps to success':>17s}")
    for task, rows in out["results"].items():
        for policy, r in rows.items():
            lo, hi = r["success_ci"]
            steps = "-" if r["steps_to_success_mean"] is None else f"{r['steps_to_success_mean']:.1f}"
            print(f"{task:10s} {policy:9s} {r['success_rate']:8.3f} {f'{lo:.3f}-{hi:.3f}':>15s} "
                  f"{r['return_mean']:8.2f} {r['episode_length_mean']:7.1f} {steps:>17s}")


if __name__ == "__main__":
    main()
