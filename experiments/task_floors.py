"""Each task's floor and ceiling: the success rate of uniformly random actions, of zero actions, of every action at
-1 ('reverse': the diff-drive robot driving straight back, towards KickBall's gate, which it starts facing away
from), and of the scripted controller (envs_mjx/scripted.py, which reads the physics state), over fresh episodes,
scored as the evaluation scores a policy (hidio_jax/evaluate.py: each slot's first episode, the task's success on
the step it ended). Where a learned policy sits between them says more than its rate alone; a high random rate
would mean a task is easier than it looks. Each policy's record also holds the task's own terms (env.metrics, as
training logs them: KickBall's ball_x, ball_out, ...) averaged over those episodes' steps and on their last step.

    python -m experiments.task_floors [--tasks goal_task,kick_ball] [--policies random,reverse] [--episodes 512]
        [--env-set max_wheel_torque=0.5 --out task_floors_weak.json]

Writes experiments/results/task_floors.json (or --out there) and prints a table. --env-set changes a field of
every task's config (a key a task lacks is refused, naming its fields).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys

import jax
import jax.numpy as jnp

import envs_mjx
from envs_mjx.scripted import POLICIES
from experiments.bench.common import stamp, write_json
from hidio_jax import config as config_lib
from hidio_jax.evaluate import binomial_ci, first_episodes
from hidio_jax.train import parse_sets

POLICY_NAMES = ("random", "zero", "scripted", "reverse")  # its index seeds its key and picks its branch: new last


def score(name: str, policy: str, episodes: int, key: jax.Array, env_overrides: dict | None = None) -> dict:
    """Success, length and return of the first episode of `episodes` slots under `policy`, on the task with
    `env_overrides` (typed fields of its config)."""
    if policy not in POLICY_NAMES:
        raise ValueError(f"unknown policy {policy!r}; valid: {list(POLICY_NAMES)}")
    run = _program(name, tuple(sorted((env_overrides or {}).items())), episodes)
    seen, succ, length, ret, (_, sums, last) = jax.device_get(run(key, POLICY_NAMES.index(policy)))
    n_success = float(succ.sum())
    return {"episodes": episodes, "finished": float(seen.mean()), "success_rate": n_success / episodes,
            "success_ci": list(binomial_ci(n_success, episodes)), "return_mean": float(ret.mean()),
            "episode_length_mean": float(length.mean()),
            "steps_to_success_mean": float(length[succ > 0].mean()) if n_success else None,
            "metrics_step_mean": {k: float(v.sum() / length.sum()) for k, v in sums.items()},
            "metrics_final_mean": {k: float(v.mean()) for k, v in last.items()}}


@functools.cache
def _program(name: str, env_overrides: tuple, episodes: int):
    """The task's first episodes under the policy whose POLICY_NAMES index `run` is given: one compiled program for
    every policy of a task (each a compile of its physics, 20-40 s on 2 cores), the policy a branch of it."""
    env = envs_mjx.make(name, **dict(env_overrides))
    benv = envs_mjx.AutoResetBatchEnv(env, episodes)
    scripted = POLICIES[name]
    shape = (episodes, env.action_size)

    # The task's own terms (env.metrics: KickBall's ball_x, ball_out, ...) over each slot's first episode: their
    # sum over its steps and their value on its last, the first a per-transition mean as training logs it.
    def follow(carry, s, action, nxt):
        live, sums, last = carry
        sums = {k: sums[k] + jnp.where(live, v, 0.0) for k, v in nxt.metrics.items()}
        last = {k: jnp.where(live, v, last[k]) for k, v in nxt.metrics.items()}
        return live & (nxt.done == 0), sums, last

    def run(key, policy_index):
        def act(s, carry, k):
            branches = (lambda: jax.random.uniform(k, shape, minval=-1.0, maxval=1.0),  # in POLICY_NAMES' order
                        lambda: jnp.zeros(shape, jnp.float32),
                        lambda: jax.vmap(lambda st: scripted(env, st))(s).astype(jnp.float32),
                        lambda: jnp.full(shape, -1.0, jnp.float32))
            return jax.lax.switch(policy_index, branches), carry

        zeros = {k: jnp.zeros(episodes, jnp.float32) for k in env.metric_names}
        return first_episodes(benv, act, follow, (jnp.ones(episodes, bool), zeros, zeros), key, env.episode_length)

    return jax.jit(run)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default=",".join(envs_mjx.NAMES))
    p.add_argument("--episodes", type=int, default=512)
    p.add_argument("--policies", default=",".join(POLICY_NAMES), help=f"some of {','.join(POLICY_NAMES)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE", help="a task config field")
    p.add_argument("--out", default="task_floors.json", help="file name under experiments/results")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if os.path.basename(args.out) != args.out or not args.out.endswith(".json"):
        p.error(f"--out must be a .json file name (it goes under experiments/results), got {args.out!r}")
    tasks = [envs_mjx.canonical_name(t) for t in args.tasks.split(",")]
    policies = args.policies.split(",")
    bad = [x for x in policies if x not in POLICY_NAMES]
    if bad:
        p.error(f"unknown policy {bad[0]!r} in --policies; valid: {list(POLICY_NAMES)}")
    try:
        raw = parse_sets(args.env_set, "--env-set")
        overrides = {t: config_lib.typed_env_overrides(t, raw) for t in tasks}
    except ValueError as e:
        p.error(str(e))
    command = " ".join(["python -m experiments.task_floors", *(sys.argv[1:] if argv is None else argv)])
    out = {**stamp(), "command": command, "env_overrides": raw, "results": {}}
    for task in tasks:
        out["results"][task] = {}
        for policy in policies:  # a policy's key is its own, whichever others run beside it
            i = POLICY_NAMES.index(policy)
            r = score(task, policy, args.episodes, jax.random.PRNGKey(1000 * args.seed + i), overrides[task])
            out["results"][task][policy] = r
            print(f"{task:10s} {policy:9s} success {r['success_rate']:.3f}", flush=True)
    path = write_json(args.out, out)
    print(f"\nSuccess of fixed policies over {args.episodes} fresh episodes per task ({path})")
    print(f"{'task':10s} {'policy':9s} {'success':>8s} {'95% CI':>15s} {'return':>8s} {'length':>7s} "
          f"{'steps to success':>17s}")
    for task, rows in out["results"].items():
        for policy, r in rows.items():
            lo, hi = r["success_ci"]
            steps = "-" if r["steps_to_success_mean"] is None else f"{r['steps_to_success_mean']:.1f}"
            print(f"{task:10s} {policy:9s} {r['success_rate']:8.3f} {f'{lo:.3f}-{hi:.3f}':>15s} "
                  f"{r['return_mean']:8.2f} {r['episode_length_mean']:7.1f} {steps:>17s}")
    print("\nThe task's terms over those episodes: mean per step / mean on the last step")
    for task, rows in out["results"].items():
        for policy, r in rows.items():
            terms = [f"{k} {v:.3g}/{r['metrics_final_mean'][k]:.3g}" for k, v in r["metrics_step_mean"].items()
                     if k not in ("success", "nonfinite_action")]
            print(f"{task:10s} {policy:9s} " + ", ".join(terms))


if __name__ == "__main__":
    main()
