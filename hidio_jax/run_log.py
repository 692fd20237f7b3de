"""A run directory's records: config.json, metrics.jsonl, TensorBoard events (tb/) and curve.png."""

from __future__ import annotations

import json
import os
import platform
from importlib import metadata

PACKAGES = ("jax", "jaxlib", "flax", "optax", "mujoco", "mujoco-mjx", "brax", "orbax-checkpoint")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def write_text_atomic(path: str, text: str) -> None:
    # A temporary file of this process's own: another writer of the same path cannot rename it away mid-write.
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_json_atomic(path: str, payload) -> None:
    write_text_atomic(path, json.dumps(payload, indent=2))


def is_primary() -> bool:
    """Whether this process writes the run's files: several hosts (`--distributed`) train one run, every process
    computes the same records, and process 0 writes them (two writers of one file race)."""
    import jax

    return jax.process_index() == 0


def write_config(run_dir: str, cfg, **extra) -> None:
    """A run dir's config.json: the ExperimentConfig, its hash and `extra`; process 0's, as RunLog's files."""
    if is_primary():
        write_json_atomic(os.path.join(run_dir, "config.json"), {**cfg.to_dict(), "config_hash": cfg.hash(), **extra})


def read_records(path: str) -> list[dict]:
    """The records of a metrics.jsonl ([] if there is none)."""
    if not os.path.isfile(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def last_record(run_dir: str) -> dict:
    """The last record of a run dir's metrics.jsonl ({} if none)."""
    records = read_records(os.path.join(run_dir, "metrics.jsonl"))
    return records[-1] if records else {}


SUPERSEDED = "metrics_superseded.jsonl"


def rewind(run_dir: str, step: int) -> float:
    """Ready a run dir's metrics.jsonl for a resume from its checkpoint at `step`, and return the run's
    total_wall_s there (0.0 if no record reaches it).

    A command killed between two checkpoints (a device's time limit, a stall, kill -9) has logged chunks that the
    resume trains again. Left in place they would be counted twice: in the curve, and in the wall-clock the next
    command adds to. They move to metrics_superseded.jsonl (appended, so nothing is lost), and so does a last line
    the kill cut short. Process 0 writes (`is_primary`); every process reads the same total_wall_s, since the
    records up to `step` are the same before and after the rewrite."""
    path = os.path.join(run_dir, "metrics.jsonl")
    if not os.path.isfile(path):
        return 0.0
    with open(path) as f:
        lines = [line for line in f.read().splitlines() if line.strip()]
    kept, later = [], []
    for i, line in enumerate(lines):
        try:
            record = json.loads(line)
        except json.JSONDecodeError as e:
            if i < len(lines) - 1:  # only the last line can be one that a kill cut short
                raise ValueError(f"{path}: line {i + 1} is not a JSON record ({e}); the run's metrics are damaged "
                                 f"before its checkpoint at {step} env steps") from e
            later.append(line)
            continue
        (kept if int(record["env_steps"]) <= step else later).append(line)
    wall = float(json.loads(kept[-1]).get("total_wall_s", 0.0)) if kept else 0.0
    if later and is_primary():
        # The superseded records first: a kill between the two writes leaves them in both files, never in neither.
        with open(os.path.join(run_dir, SUPERSEDED), "a") as f:
            f.write("".join(line + "\n" for line in later))
            f.flush()
            os.fsync(f.fileno())
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            f.write("".join(line + "\n" for line in kept))
        os.replace(tmp, path)
    return wall


def eval_points(records: list[dict]) -> list[dict]:
    """The eval records by env steps; the later record of a step is the one that counts (metrics written before
    `rewind` can hold a step twice: a resume re-logged the steps after its checkpoint)."""
    by_step = {int(r["env_steps"]): r for r in records if "eval_success_rate" in r}
    return [by_step[s] for s in sorted(by_step)]


class RunLog:
    """metrics.jsonl, TensorBoard and curve.png of a run dir, written by process 0 alone (`is_primary`)."""

    def __init__(self, run_dir: str, tensorboard: bool = True, resume_step: int | None = None):
        """`resume_step`: the checkpoint a resumed run goes on from. TensorBoard then hides the events a killed
        command logged after it (its purge_step, as `rewind` does for metrics.jsonl)."""
        self.dir = run_dir
        self.primary = is_primary()
        os.makedirs(run_dir, exist_ok=True)
        self._jsonl = open(os.path.join(run_dir, "metrics.jsonl"), "a") if self.primary else None
        self._tb = None
        if tensorboard and self.primary:
            from tensorboardX import SummaryWriter

            purge = None if resume_step is None else resume_step + 1
            self._tb = SummaryWriter(os.path.join(run_dir, "tb"), purge_step=purge)
        # A resumed run's curve starts from the evaluations its earlier commands logged.
        self.evals: list[dict] = eval_points(read_records(os.path.join(run_dir, "metrics.jsonl")))

    def write(self, record: dict) -> None:
        if not self.primary:
            return
        self._jsonl.write(json.dumps(record) + "\n")
        self._jsonl.flush()
        if self._tb is not None:
            step = int(record["env_steps"])
            for k, v in record.items():
                if k != "env_steps" and isinstance(v, int | float):
                    self._tb.add_scalar(k, v, step)
        if "eval_success_rate" in record:
            self.evals.append(record)

    def curve_points(self) -> list[dict]:
        return eval_points(self.evals)

    def plot(self, title: str) -> str | None:
        if not self.evals or not self.primary:
            return None
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        evals = self.curve_points()
        steps = [e["env_steps"] for e in evals]
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
        ax[0].plot(steps, [e["eval_success_rate"] for e in evals], marker="o")
        ax[0].set(xlabel="env steps", ylabel="success rate (deterministic)", ylim=(-0.02, 1.02), title=title)
        ax[1].plot(steps, [e["eval_return_mean"] for e in evals], marker="o", color="C1")
        ax[1].set(xlabel="env steps", ylabel="episode return", title=title)
        for a in ax:
            a.grid(alpha=0.3)
        fig.tight_layout()
        path = os.path.join(self.dir, "curve.png")
        fig.savefig(path + ".tmp.png", dpi=100)
        plt.close(fig)
        os.replace(path + ".tmp.png", path)
        return path

    def close(self) -> None:
        if self._jsonl is not None:
            self._jsonl.close()
        if self._tb is not None:
            self._tb.close()
