"""Shared, session-scoped compiled functions: MJX compiles slowly on 2 cores, so each env's rollout is compiled
once and reused by every test that needs it."""

import os
import shutil
import subprocess
import sys
import tempfile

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


# The 4-host-device checks (tests/multidevice_check.py) run in their own process, since XLA fixes the device count
# when it starts. They take about 5 minutes on 2 cores, mostly single-threaded compiles, so they start as soon as
# collection ends and run beside the rest of the suite on the other core; tests/test_multidevice.py waits for them.
MULTIDEVICE_ENV = {"XLA_FLAGS": "--xla_force_host_platform_device_count=4 --xla_cpu_use_fusion_emitters=false"}


def start_multidevice_checks() -> tuple[subprocess.Popen, str]:
    """The checks' process and its folder (their files; its stdout and stderr in files, not pipes, which would
    stall it once full while nobody reads them)."""
    out = tempfile.mkdtemp(prefix="hidio_md_")
    with open(os.path.join(out, "stdout"), "w") as so, open(os.path.join(out, "stderr"), "w") as se:
        proc = subprocess.Popen([sys.executable, "-m", "tests.multidevice_check", out],
                                cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                env={**os.environ, **MULTIDEVICE_ENV}, stdout=so, stderr=se)
    return proc, out


def pytest_collection_finish(session):
    if any(item.nodeid.startswith("tests/test_multidevice.py") and "findings" in getattr(item, "fixturenames", ())
           for item in session.items):
        session.config.multidevice = start_multidevice_checks()


def pytest_sessionfinish(session):
    started = getattr(session.config, "multidevice", None)
    if started is not None:
        proc, out = started
        if proc.poll() is None:  # the session ended before a test waited for it (-x, a deselect, a crash)
            proc.kill()
        proc.wait()
        shutil.rmtree(out, ignore_errors=True)
