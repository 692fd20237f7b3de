"""Evaluate a checkpoint's policy: the CLI behind `make eval CKPT=<run dir or step dir> EPISODES=100`.

    python -m hidio_jax.eval_checkpoint --ckpt runs/x [--episodes 100] [--seed 0] [--out eval.json] [--run-index I]

Restores only the policy (the actors), never the training state, builds the env and agent from the
checkpoint's own config, runs the deterministic evaluation (both levels for HIDIO, options switching every K
steps) on fresh episodes, prints the success rate with a 95% Wilson interval and the return, and writes eval.json
next to the checkpoints (or to --out).
"""

from __future__ import annotations

import dataclasses
import os
import sys

import jax

import envs_mjx
from hidio_jax import checkpoint as ckpt
from hidio_jax import config as config_lib
from hidio_jax.evaluate import binomial_ci, make_evaluator
from hidio_jax.experiment import make_agent
from hidio_jax.loop import init_agent
from hidio_jax.run_log import write_json_atomic


def load_policy(path: str, run: int | None = None):
    """(meta, config, env, agent, agent state holding the checkpoint's policy) of a checkpoint: a run's, or run
    `run` of a group checkpoint (runs batched into one state: its agent has the group's shapes, the run's options)."""
    meta = ckpt.read_meta(path)
    try:
        configs = [config_lib.from_dict(c) for c in meta.get("runs") or [meta["config"]]]
        for c in configs:
            c.validate()
    except (KeyError, TypeError, ValueError) as e:
        raise ckpt.CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} has a config this version cannot "
                                   f"read ({e}); it was saved with {meta.get('versions')}") from None
    if "runs" in meta and run is not None and 0 <= run < len(configs):
        from hidio_jax.batched import BatchedRuns

        family = BatchedRuns.build(configs)
        cfg, env, agent = configs[run], family.env, family.run_agents[run]
    else:  # a single run (a bad run index is refused by restore_policy, naming the valid ones)
        cfg = configs[0]
        env = envs_mjx.make(cfg.env, **dict(cfg.env_overrides))
        agent = make_agent(cfg, env)
    template = init_agent(agent, jax.random.PRNGKey(0))
    policy, _ = ckpt.restore_policy(path, agent.policy_params(template), run)
    return meta, cfg, env, agent, agent.with_policy(template, policy)


def evaluate_checkpoint(path: str, episodes: int, seed: int = 0, run: int | None = None) -> dict:
    meta, cfg, env, agent, state = load_policy(path, run)
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, eval_episodes=episodes))
    m = jax.device_get(make_evaluator(env, agent, episodes, cfg.loop.action_repeat)(state, jax.random.PRNGKey(seed)))
    lo, hi = binomial_ci(float(m["success"].sum()), episodes)
    return {"env": cfg.env, "algo": cfg.algo, "feature": cfg.hidio.feature if cfg.algo == "hidio" else None,
            "checkpoint": f"{meta['dir']}/{meta['step']}", "env_steps": meta["env_steps"], "episodes": episodes,
            "seed": seed, "success_rate": float(m["success_rate"]), "success_ci95": [lo, hi],
            "return_mean": float(m["return_mean"]), "return_std": float(m["return_std"]),
            "episode_length": float(m["episode_length"]), "config_hash": cfg.hash(), "run_index": run,
            "seed_of_run": cfg.loop.seed}


def main(argv=None) -> int:
    args = ckpt.checkpoint_cli("python -m hidio_jax.eval_checkpoint", __doc__, "episodes", 100,
                               "where to write eval.json (default: the run directory)", argv)
    result = ckpt.or_exit(evaluate_checkpoint, args.ckpt, args.episodes, args.seed, args.run_index)
    out = args.out or os.path.join(ckpt.run_dir_of(result["checkpoint"]), "eval.json")
    write_json_atomic(out, result)
    lo, hi = result["success_ci95"]
    print(f"{result['algo']} on {result['env']} at {result['env_steps']} env steps, {args.episodes} episodes: "
          f"success {result['success_rate']:.3f} (95% CI {lo:.3f}-{hi:.3f}), return {result['return_mean']:.3f} "
          f"+- {result['return_std']:.3f}; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
