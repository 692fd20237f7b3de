"""Run by tests/test_multidevice.py in a subprocess with 4 host devices (XLA reads the device count when the
backend starts, so it cannot be set inside the test session). Prints one JSON line of findings.

    XLA_FLAGS="--xla_force_host_platform_device_count=4 --xla_cpu_use_fusion_emitters=false" \\
        python -m tests.multidevice_check <tmp dir> [--slow]
"""

import dataclasses
import json
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

import envs_mjx  # noqa: F401
from hidio_jax import config as config_lib
from hidio_jax import networks, parallel, sac
from hidio_jax.train import run as train_run


def learner_split_check() -> dict:
    """One SAC update of a batch of 16: on one device, and split 4 x 4 over the mesh with the same key."""
    learner = sac.SAC(action_dim=2, hidden=(32, 32), learning_rate=1e-2, tau=0.5, target_update_period=1,
                      target_entropy=networks.target_entropy(2, 0.2))
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    batch = sac.Batch(jax.random.normal(k[0], (16, 3)), jax.random.uniform(k[1], (16, 2), minval=-1, maxval=1),
                      jax.random.normal(k[2], (16,)), jnp.full((16,), 0.9), jax.random.normal(k[3], (16, 3)))
    state = learner.init(jax.random.PRNGKey(1), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    key = jax.random.PRNGKey(2)
    one_state, one_m = jax.jit(learner.update)(state, batch, key)

    mesh = parallel.make_mesh(4)
    split = dataclasses.replace(learner, axis_name=parallel.AXIS)

    def body(s, b, kk):
        new, m = split.update(s, b, kk)
        return new, parallel.pmean(m, parallel.AXIS)

    batch_spec = jax.tree_util.tree_map(lambda _: P(parallel.AXIS), batch)
    fn = jax.jit(parallel.shard_map(body, mesh, (parallel.replicated(state), batch_spec, P()),
                                    (parallel.replicated(state), P())))
    four_state, four_m = fn(state, batch, key)
    diff = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree_util.tree_leaves(one_state),
                                                              jax.tree_util.tree_leaves(four_state), strict=True))
    loss_diff = max(abs(float(one_m[n]) - float(four_m[n])) for n in ("critic_loss", "actor_loss", "alpha_loss"))
    return {"param_max_abs_diff": diff, "loss_max_abs_diff": loss_diff,
            "critic_loss": float(one_m["critic_loss"]), "moved": float(jnp.max(jnp.abs(
                jax.tree_util.tree_leaves(one_state.critic_params)[0]
                - jax.tree_util.tree_leaves(state.critic_params)[0])))}


def replicas_check() -> dict:
    """SAC on 4 devices, two chunks: every device holds the same params (they are replicated by the gradient
    average, not by a check), each its own envs, and the second chunk ran the first one's program."""
    from hidio_jax.experiment import build

    cfg = config_lib.experiment_config("point_mass", "sac", {
        "loop.devices": 4, "loop.num_envs": 8, "loop.rollout_length": 8, "loop.updates_per_iteration": 2,
        "sac.batch_size": 32, "sac.hidden": (32, 32), "loop.warmup_steps": 64, "loop.replay_size": 1024,
        "loop.iterations_per_call": 3})
    exp = build(cfg)
    state, m = exp.trainer.chunk(exp.trainer.init(jax.random.PRNGKey(0)))
    state, m = exp.trainer.chunk(state)  # a chunk's output runs the program its input compiled
    agree = all(all(np.array_equal(np.asarray(leaf.addressable_shards[0].data), np.asarray(sh.data))
                    for sh in leaf.addressable_shards) for leaf in jax.tree_util.tree_leaves(state.agent))
    obs = [np.asarray(sh.data) for sh in state.env_state.obs.addressable_shards]
    return {"params_agree": agree, "env_shards": [o.shape[0] for o in obs],
            "envs_differ": not np.array_equal(obs[0], obs[1]), "env_steps": int(state.env_steps),
            "trained": float(m["trained"][-1]), "local_batch": exp.trainer.agent.batch_size,
            "chunk_programs": exp.trainer._cache["sharded_chunk"]._cache_size()}


def training_check(out: str) -> dict:
    """HIDIO on 4 devices end to end: 3 chunks straight, and 1 chunk then a resume for 2 (replay saved)."""
    overrides = {"loop.devices": 4, "loop.num_envs": 8, "loop.rollout_length": 8, "loop.updates_per_iteration": 2,
                 "sac.batch_size": 32, "sac.hidden": (32, 32), "hidio.worker_hidden": (32, 32),
                 "hidio.discriminator_hidden": (16,), "hidio.worker_embed": 16, "loop.warmup_steps": 64,
                 "loop.replay_size": 1024, "loop.iterations_per_call": 2, "loop.eval_every": 128,
                 "loop.eval_episodes": 4, "loop.checkpoint_every": 128, "loop.total_steps": 384}
    straight = config_lib.experiment_config("point_mass", "hidio", overrides)
    train_run(straight, os.path.join(out, "straight"), progress=False, tensorboard=False)
    cut = os.path.join(out, "cut")
    train_run(config_lib.experiment_config("point_mass", "hidio", {**overrides, "loop.total_steps": 128}), cut,
              progress=False, tensorboard=False)
    train_run(straight, cut, progress=False, tensorboard=False, resume=True)

    def records(d):
        with open(os.path.join(d, "metrics.jsonl")) as f:
            rows = [json.loads(line) for line in f]
        return {r["env_steps"]: {k: v for k, v in r.items() if k not in ("env_steps_per_s", "wall_s", "total_wall_s")}
                for r in rows}

    a, b = records(os.path.join(out, "straight")), records(cut)
    return {"steps": sorted(a), "same_metrics": a == b, "trained": a[384].get("disc_loss") is not None,
            "eval_success": a[384].get("eval_success_rate"), "devices": len(jax.devices())}


def spread_check(out: str) -> dict:
    """Four SAC seeds batched into one program (experiments.sweep.train_batched), on one device straight, and
    spread one run per device, cut after a chunk and resumed from the sharded checkpoint: the same metrics."""
    from experiments.sweep import train_batched

    overrides = {"loop.num_envs": 4, "loop.rollout_length": 4, "loop.updates_per_iteration": 2,
                 "sac.batch_size": 16, "sac.hidden": (16, 16), "loop.warmup_steps": 16, "loop.replay_size": 256,
                 "loop.iterations_per_call": 3, "loop.eval_every": 48, "loop.eval_episodes": 2,
                 "loop.checkpoint_every": 48,
                 # Raw observations: this compares float rounding across layouts, and the normaliser's division
                 # by a std from a few dozen warm-up steps magnifies it past the bound (1.7e-4 seen). The
                 # normaliser across devices is replicas_check's (statistics and params equal on every device).
                 "sac.normalize_observations": False}

    def configs(total):
        return [config_lib.experiment_config("point_mass", "sac", {**overrides, "loop.seed": s,
                                                                "loop.total_steps": total}) for s in range(4)]

    names = [f"s{s}" for s in range(4)]
    train_batched(configs(96), names, os.path.join(out, "one"), progress=False)
    spread = os.path.join(out, "spread")
    train_batched(configs(48), names, spread, progress=False, devices=4)
    resumed = train_batched(configs(96), names, spread, progress=False, devices=4)

    def records(d):
        with open(os.path.join(d, "metrics.jsonl")) as f:
            return [{k: v for k, v in json.loads(line).items() if k not in ("env_steps_per_s", "wall_s",
                                                                             "total_wall_s")} for line in f]

    worst, keys_match = 0.0, True
    for n in names:
        a, b = records(os.path.join(out, "one", "runs", n)), records(os.path.join(spread, "runs", n))
        keys_match &= [sorted(r) for r in a] == [sorted(r) for r in b]
        for ra, rb in zip(a, b, strict=True):
            for k, v in ra.items():
                v, w = np.asarray(v, np.float64), np.asarray(rb[k], np.float64)
                worst = max(worst, float(np.max(np.abs(v - w) / np.maximum(1.0, np.abs(v)))))
    return {"records": len(records(os.path.join(spread, "runs", "s0"))), "keys_match": keys_match,
            "max_rel_diff": worst, "finished": resumed["finished"]}


if __name__ == "__main__":
    findings = {"learner": learner_split_check(), "replicas": replicas_check()}
    if "--slow" in sys.argv[2:]:  # the long runs (RUN_SLOW=1): about 100 of the check's 140 CPU-s
        findings.update(training=training_check(sys.argv[1]), spread=spread_check(sys.argv[1]))
    print(json.dumps(findings, default=lambda x: float(np.asarray(x))))
