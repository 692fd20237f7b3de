"""Run by tests/test_multihost.py in the background (conftest.BACKGROUND): `python -m hidio_jax.train --distributed`
as two processes of one CPU device each to 256 env steps, then resumed from their checkpoint to 512, against one
process of two devices straight to 512. Beside the first stage, two processes that reach their first collective
LATE_S apart, as a slow compile on a busy host puts them (parallel.meet_processes). Prints one JSON line: both
runs' records, what the processes wrote and what the late pair computed.

    XLA_FLAGS=--xla_cpu_use_fusion_emitters=false python -m tests.multihost_check <tmp dir>
"""

import json
import os
import socket
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLAGS = ["--env", "point_mass", "--algo", "sac", "--devices", "2", "--no-progress",
         *[a for kv in ("loop.num_envs=8", "loop.rollout_length=8", "loop.updates_per_iteration=2",
                        "sac.batch_size=32", "sac.hidden=16,16", "loop.warmup_steps=64", "loop.replay_size=512",
                        "loop.eval_every=256", "loop.eval_episodes=2", "loop.checkpoint_every=256",
                        # 256 env steps a chunk whatever --steps says: one chunk program for every process and stage
                        "loop.iterations_per_call=4")
           for a in ("--set", kv)]]
TIMING = {"env_steps_per_s", "wall_s", "total_wall_s"}
LATE_S = 40  # past the 30 s in which XLA:CPU's Gloo sets up its communicator


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def spawn(module_args: list[str], devices_here: int, log: str) -> subprocess.Popen:
    # this process's flags (the suite's, or the module docstring's) with the device count of the one it starts
    own = [f for f in os.environ.get("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false").split()
           if not f.startswith("--xla_force_host_platform_device_count")]
    env = {**os.environ, "XLA_FLAGS": " ".join([f"--xla_force_host_platform_device_count={devices_here}", *own])}
    with open(log, "w") as out:
        return subprocess.Popen([sys.executable, "-m", *module_args], cwd=ROOT, env=env, stdout=out,
                                stderr=subprocess.STDOUT)


def train(args, devices_here: int, log: str) -> subprocess.Popen:
    return spawn(["hidio_jax.train", *args], devices_here, log)


def late_pair(out: str) -> dict[str, subprocess.Popen]:
    """Two processes of `late` below, of one device each."""
    port = free_port()
    return {f"late{i}": spawn(["tests.multihost_check", "--late", str(i), str(port)], 1,
                              os.path.join(out, f"late{i}.log")) for i in range(2)}


def late(process_id: int, port: int) -> None:
    """One process of the late pair: meet the other (train.run's first step), then a gradient-style psum."""
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from hidio_jax import config as config_lib
    from hidio_jax import parallel
    from hidio_jax.experiment import build

    jax.distributed.initialize(f"localhost:{port}", 2, process_id)
    jax.devices()  # the backend: its creation waits for every process (the topology exchange)
    if process_id == 1:
        time.sleep(LATE_S)
    parallel.meet_processes()
    mesh = Mesh(np.asarray(jax.devices()), (parallel.AXIS,))
    x = jax.make_array_from_process_local_data(NamedSharding(mesh, PartitionSpec(parallel.AXIS)),
                                               np.full(1, process_id + 1.0, np.float32))
    total = jax.jit(parallel.shard_map(lambda v: jax.lax.psum(v, parallel.AXIS), mesh, PartitionSpec(parallel.AXIS),
                                       PartitionSpec(parallel.AXIS)))(x)
    try:  # a run that leaves a process out (refused before any env is made)
        build(config_lib.experiment_config("point_mass", "sac", {"loop.devices": 1}))
        refused = ""
    except ValueError as e:
        refused = str(e)
    print(json.dumps({"psum": float(np.asarray(total.addressable_shards[0].data)[0]), "refused": refused}),
          flush=True)


def wait(procs: dict[str, subprocess.Popen], out: str) -> None:
    for name, p in procs.items():
        try:
            p.wait(timeout=600)
        except subprocess.TimeoutExpired:
            for q in procs.values():
                q.kill()
            raise
        if p.returncode != 0:
            with open(os.path.join(out, f"{name}.log")) as f:
                text = f.read()
            errors = [ln for ln in text.splitlines() if "Error" in ln or "error:" in ln]
            # the last line first reaches CI's tail of the output: the first error named, not a stack dump
            sys.exit(f"{name} failed (exit {p.returncode}):\n{text[-3000:]}\n{name} failed: "
                     f"{errors[0][:400] if errors else 'exit ' + str(p.returncode)}")


def stage(out: str, steps: int, resume: bool) -> None:
    """The 2-process run to `steps` env steps (from scratch, or resumed from its checkpoint); beside the first, the
    1-process reference straight to 2 * `steps`: the cut and resumed run must give the unbroken run's records."""
    where = ["--resume", os.path.join(out, "two")] if resume else [*FLAGS, "--run", os.path.join(out, "two")]
    port = free_port()
    procs = {f"p{i}_{steps}": train([*where, "--steps", str(steps), "--distributed", "--coordinator",
                                     f"localhost:{port}", "--num-processes", "2", "--process-id", str(i)], 1,
                                    os.path.join(out, f"p{i}_{steps}.log")) for i in range(2)}
    if not resume:
        procs["one"] = train([*FLAGS, "--run", os.path.join(out, "one"), "--steps", str(2 * steps)], 2,
                             os.path.join(out, "one.log"))
    wait(procs, out)


def late_result(out: str, i: int) -> dict:
    with open(os.path.join(out, f"late{i}.log")) as f:
        return json.loads([ln for ln in f.read().splitlines() if ln.startswith("{")][-1])


def records(d: str) -> list[dict]:
    with open(os.path.join(d, "metrics.jsonl")) as f:
        return [{k: v for k, v in json.loads(line).items() if k not in TIMING} for line in f]


if __name__ == "__main__" and sys.argv[1] == "--late":
    late(int(sys.argv[2]), int(sys.argv[3]))
elif __name__ == "__main__":
    out = sys.argv[1]
    pair = late_pair(out)
    stage(out, 256, resume=False)
    wait(pair, out)
    stage(out, 512, resume=True)
    with open(os.path.join(out, "p1_512.log")) as f:
        p1_resumed = "resumed from" in f.read()
    print(json.dumps({"two": records(os.path.join(out, "two")), "one": records(os.path.join(out, "one")),
                      "p1_resumed": p1_resumed, "late": [late_result(out, i) for i in range(2)],
                      "checkpoints": sorted(os.listdir(os.path.join(out, "two", "checkpoints")))}))
