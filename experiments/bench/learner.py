"""The bare learner: SGD steps/s of one agent update (SAC; HIDIO = scheduler + worker + discriminator) with no env
in the timed part, the ceiling of the training loop at a high replay ratio.

    python -m experiments.bench.learner [--task pusher] [--algos sac,hidio,brax] [--batches 256,1024,2048,8192]
                                        [--updates 256] [--num-envs 1024] [--set sac.hidden=256,256 ...]

The replay is synthetic (`synthetic_replay`): random values of the real record shapes with a consistent option
clock, so no physics is compiled or run and the figure is the learner's alone. Then `updates` calls of
`agent.update` are scanned in one jitted program, as the loop runs them, and timed on the second call.
`kernels/update` counts the instructions of the scanned body in the optimised
HLO that launch work (fusions, gemms and other custom calls, gathers, ...; not tuples, bitcasts or parameters): on
a GPU, where a small update is bound by launches rather than arithmetic, it is the figure to bring down.
`brax` is the peer: brax 0.14.2's own SAC SGD step (`brax_sgd_scan`) on the same shapes, batch and hidden sizes,
over synthetic batches handed to it, as its trainer scans them (ours draws its batches from the replay inside
the timed call, so the comparison leaves brax's sampling out and keeps ours in).
Writes experiments/results/learner_{cpu,gpu}.json.
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import time

import jax
import jax.numpy as jnp

import envs_mjx
from experiments.bench.common import device_name, on_gpu, stamp, write_json
from hidio_jax import config as config_lib
from hidio_jax.experiment import build
from hidio_jax.loop import run_updates
from hidio_jax.train import parse_sets

_NOT_KERNELS = {"parameter", "tuple", "get-tuple-element", "bitcast", "constant", "copy-start", "copy-done",
                "after-all", "partition-id", "replica-id", "opt-barrier", "async-done", "async-update"}
_CALLERS = {"call", "async-start"}  # their called computation's instructions count, not the caller itself


def body_kernels(hlo_text: str) -> tuple[int, int]:
    """(instructions that launch work, conditionals) in the largest while body of an optimised HLO module (the
    scanned update), the bodies of the calls it makes (plain or async) included. A nested loop or conditional
    counts as one; on a GPU each conditional is a host sync."""
    bodies = dict(re.findall(r"\n(%?[\w.\-]+) \(.*?\) -> .*? \{\n(.*?)\n\}", hlo_text, re.S))
    whiles = set(re.findall(r"body=(%?[\w.\-]+)", hlo_text))

    def count(name: str, depth: int = 0) -> tuple[int, int]:
        kernels = conds = 0
        for line in bodies.get(name, "").splitlines():
            m = re.match(r"\s*(?:ROOT )?%?[\w.\-]+ = .*?\s([a-z][\w\-]*)\(", line)
            if not m or m.group(1) in _NOT_KERNELS:
                continue
            called = re.search(r"(?:to_apply|calls)=(%?[\w.\-]+)", line)
            if m.group(1) in _CALLERS and called and depth < 8:
                k, c = count(called.group(1), depth + 1)
                kernels, conds = kernels + k, conds + c
            else:
                kernels, conds = kernels + 1, conds + (m.group(1) == "conditional")
        return kernels, conds

    return max((count(name) for name in bodies if name in whiles), default=(0, 0))


def synthetic_records(record, rows: int, key: jax.Array, option_length: int):
    """`rows` steps of records shaped like `record` (leaves [num_envs, ...]): uniform floats, no terminations, and
    for HIDIO an option clock k = t mod K with its option ends, so that windows and option transitions are laid out
    as a rollout lays them out."""
    flat, tree = jax.tree_util.tree_flatten_with_path(record)
    keys = jax.random.split(key, len(flat))
    clock = jnp.arange(rows) % option_length
    out = []
    for (path, leaf), k in zip(flat, keys, strict=True):
        name = getattr(path[-1], "key", None)
        shape = (rows, *leaf.shape)
        if name in ("k", "option_end"):
            x = clock if name == "k" else clock == option_length - 1
            x = jnp.broadcast_to(x.reshape((rows,) + (1,) * leaf.ndim), shape)
        elif name == "termination" or not jnp.issubdtype(leaf.dtype, jnp.floating):
            x = jnp.zeros(shape)
        else:
            x = jax.random.uniform(k, shape, minval=-1.0, maxval=1.0)
        out.append(x.astype(leaf.dtype))
    return jax.tree_util.tree_unflatten(tree, out)


def synthetic_replay(exp, key: jax.Array, rows: int):
    """The trainer's initial state with its replay holding `rows` synthetic steps of every env."""
    state = exp.trainer.init(key)
    records = synthetic_records(exp.trainer._cache["record"], rows, jax.random.fold_in(key, 1),
                                getattr(exp.agent, "option_length", 1))
    return state.replace(replay=jax.jit(exp.agent.insert)(state.replay, records))


def time_scanned(fn, args, count: int, repeats: int = 1) -> tuple[float, float, object]:
    """(seconds per count of a jitted fn, its compile seconds, the compiled program): the median of `repeats` timed
    calls after a warm one. A call of a millisecond or two (the loop's split) varies by half from one call to the
    next (H100: one call put HIDIO's insert at 8.8% of a step, later ones at 4.7-5.7%)."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls) / count, compile_s, compiled


def learner_setup(task: str, algo: str, batch: int, num_envs: int, overrides: dict, rows: int = 64):
    """The experiment of a bare learner at `batch` and its trainer state over a synthetic replay."""
    cfg = config_lib.experiment_config(task, algo, {
        "loop.num_envs": num_envs, "loop.rollout_length": 1, "loop.updates_per_iteration": 0,
        "loop.replay_size": rows * num_envs, "loop.warmup_steps": 0, "loop.iterations_per_call": 1,
        "sac.batch_size": batch, "loop.eval_episodes": 1, **overrides})
    exp = build(cfg)
    return exp, synthetic_replay(exp, jax.random.PRNGKey(0), rows)


def bench_one(task: str, algo: str, batch: int, updates: int, num_envs: int, overrides: dict) -> dict:
    if algo == "brax":  # its peer at our SAC's obs, action and hidden sizes (sac.hidden, with --set)
        cfg = config_lib.experiment_config(task, "sac", overrides)
        env = envs_mjx.make(task)
        run, args = brax_sgd_scan(env.observation_size, env.action_size, batch, updates, cfg.sac.hidden)
    else:
        exp, state = learner_setup(task, algo, batch, num_envs, overrides)
        agent = exp.agent

        def run(agent_state, replay, key):
            return run_updates(agent, agent_state, replay, key, updates, exp.trainer.presample)

        args = (state.agent, state.replay, jax.random.PRNGKey(1))
    wall, compile_s, compiled = time_scanned(run, args, updates)
    kernels, conds = body_kernels(compiled.as_text())
    return {"algo": algo, "batch": batch, "updates_per_s": 1 / wall, "us_per_update": 1e6 * wall,
            "kernels_per_update": kernels, "conditionals_per_update": conds, "compile_s": compile_s}


def brax_sgd_scan(obs_size: int, action_size: int, batch: int, updates: int, hidden=(256, 256)):
    """brax 0.14.2's SAC `sgd_step`, built as its train.py builds it (its networks, losses, optimizers and Polyak
    update; one device, so no pmean), scanned over `updates` presampled batches as its trainer scans them: the
    peer of our bare learner. Returns (run, args) for `time_scanned`. Its lr, gamma and tau are sac_vs_brax's
    (1e-4, 0.99, 0.005), not the task config's: they change no shape and no work per step."""
    import optax
    from brax.training import gradients
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.sac import losses as sac_losses
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.types import Transition

    net = sac_networks.make_sac_networks(obs_size, action_size, hidden_layer_sizes=tuple(hidden))
    alpha_loss, critic_loss, actor_loss = sac_losses.make_losses(net, reward_scaling=1.0, discounting=0.99,
                                                                 action_size=action_size)
    opt_alpha, opt_pi, opt_q = optax.adam(3e-4), optax.adam(1e-4), optax.adam(1e-4)
    alpha_update = gradients.gradient_update_fn(alpha_loss, opt_alpha, pmap_axis_name=None)
    critic_update = gradients.gradient_update_fn(critic_loss, opt_q, pmap_axis_name=None)
    actor_update = gradients.gradient_update_fn(actor_loss, opt_pi, pmap_axis_name=None)
    k_pi, k_q, k_data = jax.random.split(jax.random.PRNGKey(0), 3)
    pi, q = net.policy_network.init(k_pi), net.q_network.init(k_q)
    log_alpha = jnp.asarray(0.0, jnp.float32)
    norm = running_statistics.init_state(specs.Array((obs_size,), jnp.dtype("float32")))
    state = (pi, opt_pi.init(pi), q, opt_q.init(q), q, log_alpha, opt_alpha.init(log_alpha))
    ks = jax.random.split(k_data, 4)
    u = lambda k, *shape: jax.random.uniform(k, (updates, batch, *shape), minval=-1.0, maxval=1.0)  # noqa: E731
    data = Transition(observation=u(ks[0], obs_size), action=u(ks[1], action_size), reward=u(ks[2]),
                      discount=jnp.ones((updates, batch)), next_observation=u(ks[3], obs_size),
                      extras={"state_extras": {"truncation": jnp.zeros((updates, batch))}, "policy_extras": {}})

    def sgd_step(carry, tr):  # brax/training/agents/sac/train.py's sgd_step, its state as a tuple
        (pi, pi_opt, q, q_opt, target_q, log_alpha, alpha_opt), key = carry
        key, k_alpha, k_critic, k_actor = jax.random.split(key, 4)
        al_loss, new_log_alpha, alpha_opt = alpha_update(log_alpha, pi, norm, tr, k_alpha,
                                                         optimizer_state=alpha_opt)
        alpha = jnp.exp(log_alpha)
        c_loss, q, q_opt = critic_update(q, pi, norm, target_q, alpha, tr, k_critic, optimizer_state=q_opt)
        a_loss, pi, pi_opt = actor_update(pi, norm, q, alpha, tr, k_actor, optimizer_state=pi_opt)
        target_q = jax.tree_util.tree_map(lambda x, y: x * (1 - 0.005) + y * 0.005, target_q, q)
        metrics = {"critic_loss": c_loss, "actor_loss": a_loss, "alpha_loss": al_loss, "alpha": jnp.exp(new_log_alpha)}
        return ((pi, pi_opt, q, q_opt, target_q, new_log_alpha, alpha_opt), key), metrics

    def run(state, data, key):  # (final state and key, metrics [updates]), as our learner's run returns both
        return jax.lax.scan(sgd_step, (state, key), data)

    return run, (state, data, jax.random.PRNGKey(1))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="pusher")
    p.add_argument("--algos", default="sac,hidio")
    p.add_argument("--batches", default="256,1024,2048,8192")
    p.add_argument("--updates", type=int, default=256, help="SGD steps scanned in the timed call")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config overrides")
    args = p.parse_args(argv)
    task = envs_mjx.canonical_name(args.task)
    overrides = parse_sets(args.set, "--set")
    out = {"card": device_name(), **stamp(), "task": task, "num_envs": args.num_envs, "updates": args.updates,
           "overrides": {k: str(v) for k, v in overrides.items()},
           "command": " ".join(["python -m experiments.bench.learner", *(sys.argv[1:] if argv is None else argv)]),
           "rows": []}
    name = f"learner_{'gpu' if on_gpu() else 'cpu'}.json"
    for algo in args.algos.split(","):
        for b in (int(x) for x in args.batches.split(",")):
            r = bench_one(task, algo, b, args.updates, args.num_envs, overrides)
            out["rows"].append(r)
            write_json(name, out)
            print(f"{algo:6s} batch {b:5d}: {r['updates_per_s']:9,.0f} updates/s  {r['us_per_update']:8.1f} us  "
                  f"{r['kernels_per_update']:4d} kernels, {r['conditionals_per_update']} conditionals per update  "
                  f"compile {r['compile_s']:.1f} s", flush=True)
    print(f"\nbare learner on {out['card']}, {task}, {args.updates} updates per timed call")
    print(f"{'algo':6s} {'batch':>6s} {'updates/s':>10s} {'us/update':>10s} {'kernels':>8s} {'conds':>6s}")
    for r in out["rows"]:
        print(f"{r['algo']:6s} {r['batch']:6d} {r['updates_per_s']:10,.0f} {r['us_per_update']:10.1f} "
              f"{r['kernels_per_update']:8d} {r['conditionals_per_update']:6d}")


if __name__ == "__main__":
    main()
