"""Run by tests/test_multihost.py in the background (conftest.BACKGROUND): `python -m hidio_jax.train --distributed`
as two processes of one CPU device each, beside one process of two devices, to 256 env steps; then both resumed
from their checkpoints to 512. Prints one JSON line: both runs' records and what the processes wrote.

    XLA_FLAGS=--xla_cpu_use_fusion_emitters=false python -m tests.multihost_check <tmp dir>
"""

import json
import os
import socket
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLAGS = ["--env", "reacher", "--algo", "sac", "--devices", "2", "--no-progress",
         *[a for kv in ("loop.num_envs=8", "loop.rollout_length=8", "loop.updates_per_iteration=2",
                        "sac.batch_size=32", "sac.hidden=16,16", "loop.warmup_steps=64", "loop.replay_size=512",
                        "loop.eval_every=256", "loop.eval_episodes=2", "loop.checkpoint_every=256")
           for a in ("--set", kv)]]
TIMING = {"env_steps_per_s", "wall_s", "total_wall_s"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def train(args, devices_here: int, log: str) -> subprocess.Popen:
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices_here} "
                                      "--xla_cpu_use_fusion_emitters=false"}
    with open(log, "w") as out:
        return subprocess.Popen([sys.executable, "-m", "hidio_jax.train", *args], cwd=ROOT, env=env, stdout=out,
                                stderr=subprocess.STDOUT)


def stage(out: str, steps: int, resume: bool) -> None:
    """The 2-process run and the 1-process reference, side by side, to `steps` env steps."""
    def args(name):
        where = ["--resume", os.path.join(out, name)] if resume else [*FLAGS, "--run", os.path.join(out, name)]
        return [*where, "--steps", str(steps)]

    port = free_port()
    procs = {f"p{i}_{steps}": train([*args("two"), "--distributed", "--coordinator", f"localhost:{port}",
                                     "--num-processes", "2", "--process-id", str(i)], 1,
                                    os.path.join(out, f"p{i}_{steps}.log")) for i in range(2)}
    procs[f"one_{steps}"] = train(args("one"), 2, os.path.join(out, f"one_{steps}.log"))
    for name, p in procs.items():
        try:
            p.wait(timeout=600)
        except subprocess.TimeoutExpired:
            for q in procs.values():
                q.kill()
            raise
        if p.returncode != 0:
            with open(os.path.join(out, f"{name}.log")) as f:
                sys.exit(f"{name} failed:\n{f.read()[-3000:]}")


def records(d: str) -> list[dict]:
    with open(os.path.join(d, "metrics.jsonl")) as f:
        return [{k: v for k, v in json.loads(line).items() if k not in TIMING} for line in f]


if __name__ == "__main__":
    out = sys.argv[1]
    stage(out, 256, resume=False)
    stage(out, 512, resume=True)
    with open(os.path.join(out, "p1_512.log")) as f:
        p1_resumed = "resumed from" in f.read()
    print(json.dumps({"two": records(os.path.join(out, "two")), "one": records(os.path.join(out, "one")),
                      "p1_resumed": p1_resumed,
                      "checkpoints": sorted(os.listdir(os.path.join(out, "two", "checkpoints")))}))
