"""Shared, session-scoped compiled functions: MJX compiles slowly on 2 cores, so each env's rollout is compiled
once and reused by every test that needs it."""

import os

import jax
import pytest

# envs_mjx sets MJX's CPU flag on import, for the jaxlib versions that have it. XLA reads the flag when jax first
# creates a backend, so this import has to come before any computation, not before `import jax`.
import envs_mjx  # noqa: F401


def _has_gpu() -> bool:
    try:
        return any(d.platform == "gpu" for d in jax.devices())
    except RuntimeError:
        return False


def pytest_collection_modifyitems(config, items):
    skip_gpu = pytest.mark.skip(reason="needs a GPU; none present (run through the device machine)")
    skip_slow = pytest.mark.skip(reason="long run; set RUN_SLOW=1 to include it")
    for item in items:
        if "gpu" in item.keywords and not _has_gpu():
            item.add_marker(skip_gpu)
        if "slow" in item.keywords and os.environ.get("RUN_SLOW") != "1":
            item.add_marker(skip_slow)
