"""Does the observation's scale stop HIDIO from discovering options? The reproduction's HIDIO run of a task, from
the same seed: on the raw observation ("raw"), on the observation divided per dim by its mean |x| under uniformly
random actions, floored at 1 ("scaled", a fixed scale), and with the agents' running normaliser
(sac.normalize_observations, "normalized": the fix, hidio_jax/normalizer.py). Discovery shows in the discriminator's
loss falling below chance (D / 3 for uniform options) and in the worker's entropy falling; without it the worker
maximises its entropy bonus and acts at random.

    python -m experiments.obs_scale_check [--task reacher] [--steps 460000] [--variants raw,scaled,normalized]

Each variant prints a line per chunk; the JSON (experiments/results/obs_scale_<task>_{cpu,gpu}.json, or under $OUT)
holds the scale and every chunk's worker entropy, discriminator loss and scheduler entropy, at the
reproduction's settings.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Wrapper

import envs_mjx
from experiments.bench.common import RESULTS, stamp, write_json
from experiments.reproduce import driver
from hidio_jax.experiment import build

VARIANTS = ("raw", "scaled", "normalized")


class ScaledObservation(Wrapper):
    """The task with its observation divided by `scale` (per dim)."""

    def __init__(self, env, scale):
        super().__init__(env)
        self.scale = jnp.asarray(scale, jnp.float32)

    def reset(self, rng):
        s = self.env.reset(rng)
        return s.replace(obs=s.obs / self.scale)

    def step(self, state, action):
        s = self.env.step(state, action)
        return s.replace(obs=s.obs / self.scale)


def random_action_scale(env, num_envs: int = 64, steps: int = 100, seed: int = 0) -> np.ndarray:
    """Mean |x| of each observation dim over `steps` steps of uniformly random actions, floored at 1."""
    benv = envs_mjx.AutoResetBatchEnv(env, num_envs)

    def run(key):
        k0, k1 = jax.random.split(key)

        def step(s, k):
            a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
            s = benv.step(s, a)
            return s, jnp.abs(s.obs)

        _, obs = jax.lax.scan(step, benv.reset(k0), jax.random.split(k1, steps))
        return obs.mean(axis=(0, 1))

    return np.maximum(np.asarray(jax.jit(run)(jax.random.PRNGKey(seed))), 1.0)


def train(task: str, variant: str, steps: int, scale: np.ndarray) -> list[dict]:
    cfg = driver.method_config(task, "hidio_state_action", 0, steps,
                               {"sac.normalize_observations": variant == "normalized"})
    env = envs_mjx.make(cfg.env, **dict(cfg.env_overrides))
    exp = build(cfg, ScaledObservation(env, scale) if variant == "scaled" else env)
    state = exp.trainer.init(jax.random.PRNGKey(cfg.loop.seed))
    rows, t0 = [], time.time()
    while int(state.env_steps) < steps:
        state, m = exp.trainer.chunk(state)
        trained = np.asarray(m["trained"]) > 0
        if not trained.any():
            continue
        row = {"env_steps": int(state.env_steps), "wall_s": round(time.time() - t0, 1)}
        for k in ("worker_entropy", "disc_loss", "scheduler_entropy", "intrinsic_reward"):
            row[k] = float(np.asarray(m[k])[trained].mean())
        rows.append(row)
        print(f"{variant:6s} {row['env_steps']:>8d} env steps  worker entropy {row['worker_entropy']:6.2f}  "
              f"disc loss {row['disc_loss']:5.2f}  scheduler entropy {row['scheduler_entropy']:5.2f}", flush=True)
    return rows


def _earlier(path: str, result: dict) -> dict:
    """The variants of an earlier result at `path` with the same task, steps and scale ({} if none)."""
    try:
        with open(path) as f:
            old = json.load(f)
    except (OSError, ValueError):
        return {}
    scale = np.asarray(old.get("scale", []), np.float64)
    same = (all(old.get(k) == result[k] for k in ("task", "steps")) and scale.shape == np.shape(result["scale"])
            and np.allclose(scale, result["scale"]))
    if not same:
        return {}
    return {v: r if isinstance(r, dict) else {"stamp": {k: old.get(k) for k in ("date", "jax", "device", "commit")},
                                              "rows": r}
            for v, r in old.get("variants", {}).items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="reacher")
    p.add_argument("--steps", type=float, default=460_000)
    p.add_argument("--variants", default=",".join(VARIANTS))
    args = p.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    bad = [v for v in variants if v not in VARIANTS]
    try:
        task = envs_mjx.canonical_name(args.task)
        if bad:
            raise ValueError(f"unknown variant(s) {bad}; valid: {list(VARIANTS)}")
        if args.steps <= 0:
            raise ValueError(f"--steps must be > 0, got {args.steps}")
    except ValueError as e:
        p.error(str(e))
    scale = random_action_scale(envs_mjx.make(task))
    print(f"{task}: observation scale (mean |x| under random actions, floored at 1): {np.round(scale, 2).tolist()}")
    cfg = driver.method_config(task, "hidio_state_action", 0, int(args.steps), {})
    result = {**stamp(), "task": task, "steps": int(args.steps), "scale": scale.tolist(),
              "chance_disc_loss": cfg.hidio.option_dim / 3.0, "variants": {}}
    where = "gpu" if jax.default_backend() == "gpu" else "cpu"
    name = f"obs_scale_{task}_{where}.json"
    for v in variants:
        result["variants"][v] = train(task, v, int(args.steps), scale)
    # Variants run earlier at the same settings stay in the file beside these (each keeps the stamp it ran under).
    old = _earlier(os.path.join(os.environ.get("OUT") or RESULTS, name), result)
    result["variants"] = {**old, **{v: {"stamp": stamp(), "rows": rows} for v, rows in result["variants"].items()}}
    print(f"wrote {write_json(name, result)}")
    print(f"| variant | env steps | worker entropy | disc loss (chance {result['chance_disc_loss']:.2f}) |")
    print("|---|---|---|---|")
    for v, ran in result["variants"].items():
        rows = ran["rows"]
        if rows:
            last = rows[-1]
            print(f"| {v} | {last['env_steps']} | {last['worker_entropy']:.2f} | {last['disc_loss']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
