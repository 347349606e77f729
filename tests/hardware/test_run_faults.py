"""`experiments.run backend=rtde` against the emulator when a trial cannot run or is cut short:
a refused pre-flight sends no motion and writes no row; SIGTERM mid-trial stops the arm and
leaves the trial's row (failure=hardware_terminated), and the job directory records the signal
log and the fault. One line on stderr each, no traceback."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("rtde_control")

from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host  # noqa: E402
from blindjax.hardware.scene import load_scene  # noqa: E402
from blindjax.hardware.signal_log import read_log  # noqa: E402
from experiments.runner.store import TrialStore  # noqa: E402

pytestmark = pytest.mark.quiet_cpu  # the emulator runs in real time

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = "emulator_shelf_seed1"  # a scene the shelf domain's grid holds (the end-to-end test's)
MOTIONS = {"movej", "stopj", "servoj", "speedj", "movel"}


def _command(host, tmp_path):
    return [sys.executable, "-m", "experiments.run", "~experiment", "domain=shelf", "backend=rtde",
            f"robot.host={host}", f"scene={SCENE}", "contact=cpf", "n_scenes=1",
            f"backend.log_dir={tmp_path / 'logs'}", f"hydra.run.dir={tmp_path / 'run'}"]


def _emulator(**config):
    scene = load_scene(SCENE)
    return EmulatorProcess(EmulatorConfig(host=free_loopback_host(), q_start=tuple(scene.q_start),
                                          **config), boxes=scene.emulator_boxes())


def _rows(tmp_path):
    return TrialStore(tmp_path / "run").read().to_pylist()


def test_a_refused_preflight_moves_nothing_and_writes_no_row(tmp_path):
    with _emulator(remote_control=False) as emu:
        proc = subprocess.run(_command(emu.config.host, tmp_path), cwd=ROOT, capture_output=True,
                              text=True, timeout=600)
        commands = {c["name"] for c in emu.snapshot()["commands"]}
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    (line,) = [x for x in proc.stderr.splitlines() if x.startswith("error:")]
    assert "pre-flight refused" in line and "not in Remote Control" in line
    assert not commands & MOTIONS and _rows(tmp_path) == []
    record = json.loads((tmp_path / "run" / "hardware.json").read_text())
    assert record["ended"]["error"] == "PreflightRefused" and record["fault"] is None
    _, events = read_log(record["log_dir"])
    assert events[-1]["kind"] == "preflight" and not events[-1]["passed"]


def test_sigterm_mid_trial_stops_the_arm_and_leaves_the_trials_row(tmp_path):
    with _emulator() as emu:
        proc = subprocess.Popen(_command(emu.config.host, tmp_path), cwd=ROOT, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 500
            while not any(c["name"] == "movej" for c in emu.snapshot()["commands"]):
                assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1][-3000:]
                time.sleep(0.02)
            os.kill(proc.pid, signal.SIGTERM)  # the first motion (or the planning after it)
            _, stderr = proc.communicate(timeout=120)
        finally:
            proc.kill()
        time.sleep(0.3)
        snap = emu.snapshot()
    assert proc.returncode == 128 + signal.SIGTERM, stderr[-3000:]
    assert "Traceback" not in stderr and "the trial was terminated" in stderr
    (row,) = _rows(tmp_path)
    assert row["failure"] == "hardware_terminated" and not row["success"] and row["backend"] == "rtde"
    record = json.loads((tmp_path / "run" / "hardware.json").read_text())
    assert record["ended"]["error"] == "Interrupted" and record["ended"]["reason"] == "terminated"
    assert record["ended"]["stop"]  # what was sent to stop the arm, or that nothing moved
    samples, events = read_log(record["log_dir"])
    fault = [e for e in events if e["kind"] == "fault"]
    assert len(fault) == 1 and fault[0]["reason"] == "terminated"
    assert len(samples["t"]) > 0
    # the arm is at rest and no program runs on the controller
    assert snap["runtime_state"] == 1 and max(abs(v) for v in snap["qd"]) < 0.01
