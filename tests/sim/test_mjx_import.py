"""blindjax's import of MJX leaves out MuJoCo's notice about the absent Warp backend, and only it."""

import importlib.util
import subprocess
import sys

import pytest

from blindjax.sim.mjx_import import WARP_NOTICES


def _stdout(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, timeout=300).stdout


@pytest.mark.skipif(importlib.util.find_spec("warp") is not None,
                    reason="warp is installed: MuJoCo prints no notice to leave out")
def test_the_warp_notice_is_left_out():
    raw = _stdout("from mujoco import mjx")
    assert any(line.startswith(WARP_NOTICES) for line in raw.splitlines())  # the check can fail
    ours = _stdout("import blindjax.sim; print('imported')")
    assert ours.splitlines() == ["imported"]
