"""Shared fixtures."""

import atexit
import contextlib
import fcntl
import os
import shutil
import tempfile

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run, so CI is reproducible (a new example is a
# code change, not luck).
settings.register_profile("blindjax", derandomize=True)
settings.load_profile("blindjax")

# Offscreen MuJoCo rendering through EGL (Mesa on the development machines); must be set before
# the first `import mujoco`. A machine without EGL still runs everything but the render test.
os.environ.setdefault("MUJOCO_GL", "egl")

# One XLA compilation cache for the whole session: many tests, and the experiment runs they start
# as subprocesses, compile the same loop; the first compile is written, the others read it. Set in
# the environment before jax is imported, so subprocesses and xdist workers (which inherit it from
# the process that made it) share the directory; the process that made it removes it at exit.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="blindjax-test-xla-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)

# Scene choices (experiments.runner.scene_choice) are cached per session, not in the user's home.
if "BLINDJAX_SCENE_CACHE" not in os.environ:
    _scenes = tempfile.mkdtemp(prefix="blindjax-test-scenes-")
    os.environ["BLINDJAX_SCENE_CACHE"] = _scenes
    atexit.register(shutil.rmtree, _scenes, ignore_errors=True)

# The suite runs on xdist workers (pyproject's addopts). Tests marked `quiet_cpu` (the arm
# emulator's real-time 500 Hz loop, motion timeouts, braking times measured on the wall clock)
# run alone: a readers-writer lock over files shared by the workers, taken around each test's
# whole protocol (its fixtures' setup included). The turnstile keeps a stream of ordinary tests
# from starving a waiting quiet one.
if "BLINDJAX_TEST_LOCKS" not in os.environ:
    _locks = tempfile.mkdtemp(prefix="blindjax-test-locks-")
    os.environ["BLINDJAX_TEST_LOCKS"] = _locks
    atexit.register(shutil.rmtree, _locks, ignore_errors=True)


@contextlib.contextmanager
def _cpu_lock(exclusive: bool):
    root = os.environ["BLINDJAX_TEST_LOCKS"]
    with open(os.path.join(root, "turnstile"), "a") as turn, open(os.path.join(root, "cpu"), "a") as cpu:
        fcntl.flock(turn, fcntl.LOCK_EX)
        fcntl.flock(cpu, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        fcntl.flock(turn, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(cpu, fcntl.LOCK_UN)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if "PYTEST_XDIST_WORKER" not in os.environ:
        return (yield)
    with _cpu_lock(item.get_closest_marker("quiet_cpu") is not None):
        return (yield)


# Seconds per test file in a full xdist run (2 cores, 2026-12-22, `--durations=0`, setup and call
# summed), heaviest first. The workers take whole files (`--dist loadfile`) in collection order, so
# the heavy files go first and the light ones fill in at the end (longest job first keeps the
# last worker from running alone for minutes). A file not listed counts as light.
FILE_SECONDS = {
    "tests/test_loop.py": 500, "tests/experiments/test_run.py": 249,
    "tests/world/test_scenes.py": 186, "tests/experiments/test_contact_eval.py": 164,
    "tests/contact/test_cpf.py": 152, "tests/hardware/test_end_to_end.py": 143,
    "tests/experiments/test_own_domain.py": 120, "tests/experiments/test_apps.py": 20,
    "tests/planning/test_search.py": 126, "tests/hardware/test_rtde_backend.py": 125,
    "tests/robot/test_observer.py": 117, "tests/regression/test_identical_trials.py": 116,
    "tests/occupancy/test_unet.py": 102, "tests/occupancy/test_diffusion.py": 89,
    "tests/sim/test_mjx.py": 85, "tests/experiments/test_scene_stats.py": 81,
    "tests/planning/test_costs.py": 72, "tests/contact/test_link_estimator.py": 64,
    "tests/occupancy/test_learned.py": 59, "tests/occupancy/test_train.py": 47,
    "tests/sim/test_mjx_scene.py": 46, "tests/test_packaging.py": 44,
    "tests/contact/test_posterior.py": 43, "tests/contact/test_nnls.py": 43,
    "tests/planning/test_hashtable.py": 38, "tests/hardware/test_run_faults.py": 37,
}


def pytest_collection_modifyitems(session, config, items):
    # stable: a file's tests keep their order
    items.sort(key=lambda item: -FILE_SECONDS.get(item.nodeid.split("::")[0], 0))


@pytest.fixture
def x64():
    """Enable jax float64 for one test and restore the previous setting afterwards.

    Request it by name (`def test_f(x64): ...`); arrays created inside the test may be float64.
    """
    import jax

    previous = bool(jax.config.read("jax_enable_x64"))
    jax.config.update("jax_enable_x64", True)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", previous)
