"""Our SAC loop (and the HIDIO loop) against brax's SAC trainer: env steps/s on the same task, envs, batch and
updates per env step, in one command.

    python -m experiments.bench.sac_vs_brax [--task pusher] [--num-envs 1024] [--batch 2048] [--updates 32]
                                            [--replay 1048576] [--steps 1200000] [--skip hidio]

Both sides: one env step of every env, then `updates` SGD steps of batch `batch`; (256, 256) networks, lr 1e-4,
gamma 0.99, tau 0.005, learned alpha, a replay of `replay` transitions, `num_envs // ...` warm-up. brax's figure is
its own 'training/sps' of its last training epoch (compile excluded); ours is timed over whole jitted chunks after
the first (compile excluded). brax 0.14.2's trainer calls jax.device_put_replicated, which jax >= 0.10 removed:
a shim for it is installed here, in the benchmark only. Writes experiments/results/sac_vs_brax_{cpu,gpu}.json.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp

import envs_mjx
from experiments.bench.common import device_name, on_gpu, stamp, write_json
from hidio_jax import config as config_lib
from hidio_jax.experiment import build


def install_brax_shim() -> None:
    if hasattr(jax, "device_put_replicated"):
        return

    def device_put_replicated(x, devices):
        return jax.tree_util.tree_map(lambda a: jax.device_put(jnp.stack([a] * len(devices)), devices[0]), x)

    jax.device_put_replicated = device_put_replicated


def ours(task, algo, num_envs, batch, updates, replay, warmup, measure_steps) -> dict:
    cfg = config_lib.experiment_config(task, algo, {
        "loop.num_envs": num_envs, "loop.rollout_length": 1, "loop.updates_per_iteration": updates,
        "sac.batch_size": batch, "sac.hidden": (256, 256), "sac.learning_rate": 1e-4, "sac.gamma": 0.99,
        "sac.tau": 0.005, "sac.target_update_period": 1, "loop.replay_size": replay, "loop.warmup_steps": warmup,
        "loop.iterations_per_call": max(1, measure_steps // (2 * num_envs)), "loop.eval_episodes": 1})
    exp = build(cfg)
    t0 = time.perf_counter()
    state = exp.trainer.init(jax.random.PRNGKey(0))
    state, m = exp.trainer.chunk(state)  # compile, warm-up and replay fill
    jax.block_until_ready(state.env_steps)
    compile_and_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    start = int(state.env_steps)
    for _ in range(2):
        state, m = exp.trainer.chunk(state)
    steps = int(state.env_steps) - start  # int() waits for the device
    wall = time.perf_counter() - t0
    assert float(m["trained"][-1]) == 1.0, "the timed chunks must be training"
    return {"env_steps_per_s": steps / wall, "first_chunk_s": compile_and_first, "timed_env_steps": steps,
            "replay_ratio": cfg.replay_ratio}


def brax_sac(task, num_envs, batch, updates, replay, warmup, steps, hook=None, env_overrides=None,
             normalize_observations=False) -> dict:
    """brax's SAC trainer on our env (built with `env_overrides`); `hook(step, metrics)`, if given, after each of its
    progress calls. `normalize_observations`: brax's own switch, set as our loop's config has it so that both sides
    do the same work (brax updates its running statistics either way; with it on, its networks also read the
    normalised observation, as ours do)."""
    install_brax_shim()
    import functools

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac_train

    env = envs_mjx.make(task, **(env_overrides or {}))
    records = []

    def progress(n, metrics):
        records.append((n, {k: float(v) for k, v in metrics.items() if k.startswith("training/")}))
        if hook is not None:
            hook(n, metrics)

    t0 = time.perf_counter()
    sac_train.train(
        environment=env, num_timesteps=steps, episode_length=env.episode_length, num_envs=num_envs,
        num_eval_envs=num_envs, learning_rate=1e-4, discounting=0.99, batch_size=batch, num_evals=4,
        tau=0.005, min_replay_size=warmup, max_replay_size=replay, grad_updates_per_step=updates,
        network_factory=functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(256, 256)),
        normalize_observations=normalize_observations, progress_fn=progress, seed=0)
    total = time.perf_counter() - t0
    sps = [m["training/sps"] for _, m in records if "training/sps" in m]
    return {"env_steps_per_s": sps[-1], "sps_per_epoch": sps, "total_s": total,
            "normalize_observations": normalize_observations}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="pusher")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--batch", type=int, default=2048)
    p.add_argument("--updates", type=int, default=32, help="SGD steps per env step (of all envs)")
    p.add_argument("--replay", type=int, default=1 << 20)
    p.add_argument("--warmup", type=int, default=8192)
    p.add_argument("--steps", type=int, default=1_200_000, help="brax's num_timesteps; ours times 2 chunks of half")
    p.add_argument("--skip", default="", help="comma-separated: ours, hidio, brax")
    args = p.parse_args(argv)
    task = envs_mjx.canonical_name(args.task)
    skip = set(filter(None, args.skip.split(",")))
    card = device_name()
    out = {"card": card, **stamp(), "task": task, "num_envs": args.num_envs, "batch": args.batch,
           "updates_per_env_step": args.updates, "replay_size": args.replay,
           "replay_ratio": args.updates * args.batch / args.num_envs,
           "command": " ".join(["python -m experiments.bench.sac_vs_brax", *(sys.argv[1:] if argv is None else argv)])}
    name = f"sac_vs_brax_{'gpu' if on_gpu() else 'cpu'}.json"
    measure = args.steps // 2
    normalize = config_lib.experiment_config(task, "sac").sac.normalize_observations  # as `ours` runs it
    for label, fn in (("sac", lambda: ours(task, "sac", args.num_envs, args.batch, args.updates, args.replay,
                                            args.warmup, measure)),
                      ("brax_sac", lambda: brax_sac(task, args.num_envs, args.batch, args.updates, args.replay,
                                                    args.warmup, args.steps, normalize_observations=normalize)),
                      ("hidio", lambda: ours(task, "hidio", args.num_envs, args.batch, args.updates, args.replay,
                                             args.warmup, measure))):
        if {"sac": "ours", "brax_sac": "brax", "hidio": "hidio"}[label] in skip:
            continue
        r = fn()
        out[label] = r
        out[f"{label}_env_steps_per_s"] = r["env_steps_per_s"]
        print(f"{label:9s} {r['env_steps_per_s']:12,.0f} env steps/s", flush=True)
        write_json(name, out)  # after every part: a run cut short keeps what it measured
    for label in ("sac", "hidio"):
        if f"{label}_env_steps_per_s" in out and "brax_sac_env_steps_per_s" in out:
            out[f"{label}_over_brax"] = out[f"{label}_env_steps_per_s"] / out["brax_sac_env_steps_per_s"]
    write_json(name, out)
    print(f"\n{task} on {card}: {args.num_envs} envs, batch {args.batch}, {args.updates} updates per env step "
          f"(replay ratio {out['replay_ratio']:.0f}), replay {args.replay}")
    print(f"{'loop':10s} {'env steps/s':>12s} {'vs brax SAC':>12s}")
    for label in ("sac", "hidio", "brax_sac"):
        if f"{label}_env_steps_per_s" in out:
            ratio = out.get(f"{label}_over_brax", 1.0 if label == "brax_sac" else float("nan"))
            print(f"{label:10s} {out[f'{label}_env_steps_per_s']:12,.0f} {ratio:12.2f}x")


if __name__ == "__main__":
    main()
