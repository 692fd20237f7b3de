"""MJX versions of HIDIO's four sparse-reward tasks: `envs_mjx.make(name, **overrides)`.

Names: reacher, pusher, goal_task (or goaltask), kick_ball (or kickball): the paper's (`NAMES`); and point_mass,
not the paper's, the cheapest real MJX task, for tests of the training machinery (`DEV_NAMES`). Overrides are
fields of the task's config dataclass (`envs_mjx.config_class(name)`); an unknown name or field raises ValueError
listing the valid ones.
"""

from __future__ import annotations

import functools
import os
from importlib import metadata

# MJX on the CPU: XLA's fusion emitters made deep kinematic chains (the 7-link arm) about 1000x slower.
# The flag must be in place before jax creates its CPU backend, so it is set on import, ahead of jax.
# jaxlib >= 0.11 no longer knows the flag and aborts on it (seen on the GPU machine's 0.11.2), so it is
# set only for the jaxlib versions that have it.
_CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"


def _jaxlib_has_cpu_flag() -> bool:
    try:
        major, minor = (int(x) for x in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return False
    return (major, minor) < (0, 11)


if _jaxlib_has_cpu_flag() and _CPU_FLAG.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _CPU_FLAG).strip()

from envs_mjx.base import MjxEnv, TaskConfig, replace_config  # noqa: E402
from envs_mjx.goal_task import GoalTask  # noqa: E402
from envs_mjx.kick_ball import KickBall  # noqa: E402
from envs_mjx.point_mass import PointMass  # noqa: E402
from envs_mjx.pusher import Pusher  # noqa: E402
from envs_mjx.reacher import Reacher  # noqa: E402
from envs_mjx.wrappers import ActionRepeatBatchEnv, AutoResetBatchEnv  # noqa: E402

REGISTRY: dict[str, type[MjxEnv]] = {
    "reacher": Reacher,
    "pusher": Pusher,
    "goal_task": GoalTask,
    "kick_ball": KickBall,
    "point_mass": PointMass,
}
ALIASES = {"goaltask": "goal_task", "kickball": "kick_ball"}
DEV_NAMES = ("point_mass",)
NAMES = tuple(n for n in REGISTRY if n not in DEV_NAMES)  # the paper's four


def canonical_name(name: str) -> str:
    key = ALIASES.get(name.lower(), name.lower())
    if key not in REGISTRY:
        raise ValueError(f"unknown env {name!r}; valid: {sorted(REGISTRY)} (aliases: {sorted(ALIASES)})")
    return key


def config_class(name: str) -> type[TaskConfig]:
    return REGISTRY[canonical_name(name)].config_cls


def make(name: str, **overrides) -> MjxEnv:
    """The task `name` with its paper defaults, changed by `overrides` (fields of its config). The same config
    gives the same instance (an env is immutable: its reset and step are pure), so that every program built on
    it reuses the traces of its jitted reset and step (envs_mjx/base.py)."""
    cls = REGISTRY[canonical_name(name)]
    config = replace_config(cls.config_cls(), overrides)
    try:
        hash(config)
    except TypeError:  # a field given as an unhashable value (a list): a fresh instance
        return cls(config)
    return _instance(cls, config)


@functools.lru_cache(maxsize=64)
def _instance(cls: type[MjxEnv], config: TaskConfig) -> MjxEnv:
    return cls(config)


__all__ = [
    "ActionRepeatBatchEnv", "AutoResetBatchEnv", "DEV_NAMES", "MjxEnv", "NAMES", "TaskConfig", "canonical_name",
    "config_class", "make",
]
