"""Shared, session-scoped compiled functions: MJX compiles slowly on 2 cores, so each env's rollout is compiled
once and reused by every test that needs it."""

import json
import os
import shutil
import subprocess
import sys
import tempfile

# A compilation cache for this session and the processes it starts (jax reads the variable when it is imported):
# the same program built again by another Trainer, another test or another process (a resumed run, the background
# checks' cut-and-resume runs) is loaded instead of compiled again. A fresh folder per session, removed at its end
# by the process that made it: under pytest-xdist the controller, whose workers inherit the variable and share it.
_OWN_CACHE = "JAX_COMPILATION_CACHE_DIR" not in os.environ
if _OWN_CACHE:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="hidio_jax_cache_")
_CACHE = os.environ["JAX_COMPILATION_CACHE_DIR"]
# The background checks (below) train on point_mass, whose programs are small and compile-bound: for them XLA's
# LLVM backend runs at -O0, about half the compile time. The suite's own processes keep optimised code: the paper's
# tasks' physics runs 3.5-5x slower at -O0 (2 CPU cores, 16 envs x 100 steps: KickBall 6.5 s against 2.2 s, GoalTask
# 7.1 against 1.8, Reacher 1.0 against 0.2) for a compile only 1.3-1.5x faster, and their rollouts run many times.
FAST_COMPILE = "--xla_backend_optimization_level=0"
# Set in the workers of `pytest -n N` (pytest-xdist; `make test` runs two).
_XDIST_WORKER = os.environ.get("PYTEST_XDIST_WORKER")
# The long runs too (the `slow` marker; the background checks' long parts).
RUN_SLOW = os.environ.get("RUN_SLOW") == "1"

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_compilation_cache_dir", _CACHE)  # in case a plugin imported jax before this file

# envs_mjx sets MJX's CPU flag on import, for the jaxlib versions that have it. XLA reads the flag when jax first
# creates a backend, so this import has to come before any computation, not before `import jax`.
import envs_mjx  # noqa: E402, F401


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
        if "slow" in item.keywords and not RUN_SLOW:
            item.add_marker(skip_slow)
    if _XDIST_WORKER:
        # `make test` hands whole modules to its workers in this order (--dist loadfile --no-loadscope-reorder):
        # the longest first, so that no long one is left to run alone at the end. Every worker sorts alike.
        items.sort(key=lambda item: _module_rank(item.nodeid))


# The modules that take longest on 2 cores (a worker's time in each, in-process compiles and the subprocesses they
# wait on), longest first, so that the two workers end together; the rest follow in collection order. The
# background checks' modules come late: their processes, started at collection, are done by then.
LONGEST_FIRST = ("test_envs", "test_hidio_learning", "test_hidio", "test_checkpoint", "test_fidelity_arms",
                 "test_sweep", "test_hiro", "test_task_floors", "test_last_chunk", "test_reproduce",
                 "test_fixed_solver", "test_hippo", "test_sac_learning", "test_fidelity_pioneer", "test_rewards",
                 "test_multidevice", "test_multihost", "test_bench", "test_normalizer", "test_kick_ball_shaping",
                 "test_train_cli")


def _module_rank(nodeid: str) -> int:
    name = os.path.splitext(os.path.basename(nodeid.split("::")[0]))[0]
    return LONGEST_FIRST.index(name) if name in LONGEST_FIRST else len(LONGEST_FIRST)


# Checks that need processes of their own, since XLA fixes the device count when it starts: the 4-host-device
# checks (tests/multidevice_check.py, under 35 CPU-s; 140 with its long runs) and the two-process jax.distributed
# run (tests/multihost_check.py, 133 CPU-s, a long run), both on the cheap point_mass task. Mostly single-threaded
# compiles, they start as soon as collection ends and run beside the rest of the suite (under pytest-xdist, when
# their module's first test asks: a worker's own core); the tests of the module named for each take its JSON line
# through a `findings` fixture (`background_findings`), and the checks start only where such a test was collected
# and is not skipped. Each takes the suite's XLA flags (MJX's CPU flag), FAST_COMPILE and its own, and `--slow`
# with RUN_SLOW (the multi-device check's long runs).
BACKGROUND = {
    "tests/test_multidevice.py": ("tests.multidevice_check",
                                  f"{FAST_COMPILE} --xla_force_host_platform_device_count=4"),
    "tests/test_multihost.py": ("tests.multihost_check", FAST_COMPILE),
}


def start_background(module: str, extra_xla_flags: str) -> tuple[subprocess.Popen, str]:
    """The checks' process and its folder (their files; its stdout and stderr in files, not pipes, which would
    stall it once full while nobody reads them)."""
    out = tempfile.mkdtemp(prefix="hidio_bg_")
    flags = f"{os.environ.get('XLA_FLAGS', '')} {extra_xla_flags}".strip()
    with open(os.path.join(out, "stdout"), "w") as so, open(os.path.join(out, "stderr"), "w") as se:
        proc = subprocess.Popen([sys.executable, "-m", module, out, *(["--slow"] if RUN_SLOW else [])],
                                cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                env={**os.environ, "XLA_FLAGS": flags}, stdout=so, stderr=se)
    return proc, out


def _started(config) -> dict:
    if not hasattr(config, "background"):
        config.background = {}
    return config.background


def pytest_collection_finish(session):
    if _XDIST_WORKER:  # every worker collects every test: each module's own worker starts its checks when it needs them
        return
    for path, (module, flags) in BACKGROUND.items():
        if any(item.nodeid.startswith(path) and "findings" in getattr(item, "fixturenames", ())
               and not item.get_closest_marker("skip") for item in session.items):
            _started(session.config)[path] = start_background(module, flags)


def background_findings(config, path: str, timeout_s: float = 1500) -> dict:
    """The JSON line printed by the background checks of test module `path` (started now if collection did not)."""
    started = _started(config)
    if path not in started:
        started[path] = start_background(*BACKGROUND[path])
    proc, out = started[path]
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"{BACKGROUND[path][0]} ran past {timeout_s:.0f} s")

    def read(name):
        with open(os.path.join(out, name)) as f:
            return f.read()

    if proc.returncode != 0:
        err = read("stderr")
        # the reason first and last: CI shows the short summary and the tail of the output
        reason = f"{BACKGROUND[path][0]} exited {proc.returncode}: {(err.strip().splitlines() or [''])[-1][:300]}"
        pytest.fail(f"{reason}\n{read('stdout')[-3000:]}{err[-3000:]}\n{reason}")
    return json.loads(read("stdout").strip().splitlines()[-1])


def background_dir(config, path: str) -> str:
    """The folder the background checks of test module `path` wrote their runs to (after `background_findings`)."""
    return _started(config)[path][1]


def pytest_sessionfinish(session):
    for proc, out in _started(session.config).values():
        if proc.poll() is None:  # the session ended before a test waited for it (-x, a deselect, a crash)
            proc.kill()
        proc.wait()
        shutil.rmtree(out, ignore_errors=True)
    if _OWN_CACHE:  # this session's own, not one given from outside
        shutil.rmtree(_CACHE, ignore_errors=True)
