"""What every benchmark shares: the device's name, and writing results where BENCHMARKS.md cites them."""

from __future__ import annotations

import datetime
import json
import os
import platform

import jax

RESULTS = os.path.join(os.path.dirname(os.path.dirname(__file__)), "results")


def device_name() -> str:
    dev = jax.devices()[0]
    if dev.platform == "gpu":
        return dev.device_kind
    return f"cpu ({os.cpu_count()} cores, {platform.processor() or platform.machine()})"


def on_gpu() -> bool:
    return jax.devices()[0].platform == "gpu"


def write_json(name: str, payload: dict, out_dir: str | None = None) -> str:
    out_dir = out_dir or os.environ.get("OUT") or RESULTS
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, name)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(payload, f, indent=2, sort_keys=False)
    os.replace(tmp, path)  # never a half-written result
    return path


def stamp() -> dict:
    return {"date": datetime.date.today().isoformat(), "jax": jax.__version__, "device": device_name(),
            "xla_flags": os.environ.get("XLA_FLAGS", "")}
