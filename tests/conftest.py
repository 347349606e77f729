"""Shared fixtures."""

import os

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run, so CI is reproducible (a new example is a
# code change, not luck).
settings.register_profile("blindjax", derandomize=True)
settings.load_profile("blindjax")

# Offscreen MuJoCo rendering through EGL (Mesa on the development machines); must be set before
# the first `import mujoco`. A machine without EGL still runs everything but the render test.
os.environ.setdefault("MUJOCO_GL", "egl")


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
