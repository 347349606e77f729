"""backend=rtde through the real ur-rtde client against the emulator: limits refuse before any
command, a contact is detected, stopped and retracted, faults stop the trial with their reason
and the signal log holds everything up to them."""

import json
import pathlib
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("rtde_control")

from blindjax.hardware.config import ReplayConfig  # noqa: E402
from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host  # noqa: E402
from blindjax.hardware.replay import ReplayBackend  # noqa: E402
from blindjax.hardware.rtde_backend import (  # noqa: E402
    PathRefused,
    RTDEBackend,
    RTDEConfig,
    check_path,
)
from blindjax.hardware.signal_log import read_log  # noqa: E402
from blindjax.robot import link_frames, ur10e  # noqa: E402
from blindjax.world.grid import VoxelGrid  # noqa: E402

Q0 = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
ROBOT = ur10e()
GRID = VoxelGrid.create([-1.0, -1.0, -0.2], [10, 10, 10], 0.2)


def _turn(dq0):
    q = Q0.copy()
    q[0] += dq0
    return q


def _box_at_wrist(dq0):
    """A 10 cm box where wrist 2's origin is after turning the base by dq0."""
    frames = np.asarray(link_frames(ROBOT, jnp.asarray(_turn(dq0), jnp.float32)))
    return {"center": frames[5, :3, 3].tolist(), "half_extents": [0.05, 0.05, 0.05]}


def _run(backend, path):
    path = np.asarray(path)[None]
    return backend(path, np.array([path.shape[1]]), None, None)


@pytest.fixture
def emulator_with(tmp_path):
    started = []

    def make(boxes=()):
        host = free_loopback_host()
        emu = EmulatorProcess(EmulatorConfig(host=host, q_start=tuple(Q0)), boxes=boxes).start()
        started.append(emu)
        backend = RTDEBackend(GRID, ROBOT, RTDEConfig(host=host, log_dir=str(tmp_path / "logs")))
        started.append(backend)
        return emu, backend

    yield make
    for thing in reversed(started):
        (thing.close if isinstance(thing, RTDEBackend) else thing.stop)()


def test_limits_refuse_a_path_before_any_command(emulator_with):
    emu, backend = emulator_with()
    beyond_joint = np.stack([Q0, Q0 + np.array([0, 0, 3.3, 0, 0, 0])])  # elbow past π
    into_floor = np.stack([Q0, np.array([0.0, 1.2, 0.5, 0.0, 0.0, 0.0])])
    with pytest.raises(PathRefused, match="joint 3.*outside the joint limits"):
        _run(backend, beyond_joint)
    with pytest.raises(PathRefused, match="leaves the workspace"):
        _run(backend, into_floor)
    with pytest.raises(ValueError, match="one scene at a time"):
        backend(np.stack([beyond_joint, beyond_joint]), np.array([2, 2]), None, None)
    assert emu.snapshot()["commands"] == []  # nothing reached the controller
    with pytest.raises(Exception, match="joint_speed"):
        RTDEConfig(joint_speed=2.5)


def test_check_path_workspace_matches_forward_kinematics():
    # Shoulder and elbow lowered: DH frame 3 (wrist 1) goes below the floor, frame 2 does not;
    # z from the DH closed form d1 + a2 sin(q2) + a3 sin(q2 + q3) (a2, a3 < 0).
    q = np.array([0.0, 1.2, 0.5, 0.0, 0.0, 0.0])
    z_wrist = 0.1807 - 0.6127 * np.sin(1.2) - 0.57155 * np.sin(1.7)
    assert 0.1807 - 0.6127 * np.sin(1.2) > -0.72 > z_wrist
    with pytest.raises(PathRefused, match=rf"DH frame 3's origin \[.*, {z_wrist:.3f}\]"):
        check_path(ROBOT, RTDEConfig(), np.stack([q, q]))
    check_path(ROBOT, RTDEConfig(workspace_lo=(-1.4, -1.4, -1.0)), np.stack([q, q]))


def test_contact_is_detected_stopped_and_retracted(emulator_with):
    emu, backend = emulator_with(boxes=[_box_at_wrist(0.35)])
    ex = _run(backend, [Q0, _turn(0.6)])
    assert bool(ex.contact[0]) and not bool(ex.reached[0])
    assert int(ex.failed_edge[0]) == 0 and int(ex.n_done[0]) == 0
    assert 0.05 < float(ex.q_col[0, 0]) < 0.35  # stopped before the box's centre
    np.testing.assert_allclose(np.asarray(ex.q_end[0]), Q0, atol=1e-6)
    snap = emu.snapshot()
    np.testing.assert_allclose(snap["q"], Q0, atol=5e-3)  # the arm is back at the edge's start
    assert [c["name"] for c in snap["commands"]] == ["movej", "stopj", "movej"]
    assert ex.signals.residual.shape == (1, 64, 6)
    assert np.max(np.abs(np.asarray(ex.signals.residual[0, :, 0]))) > 6.0  # base joint fired
    samples, events = read_log(backend.log_dir)
    kinds = [e["kind"] for e in events]
    assert kinds[:2] == ["call", "moveJ"] and "detected" in kinds and "retracted" in kinds
    assert samples["t"].shape[0] > 100 and np.all(np.diff(samples["t"]) > 0)

    # backend=replay: the observer re-run offline on the Parquet log (not the live loop's
    # state) detects at the same sample, and the record matches the online one.
    replay = ReplayBackend(GRID, ROBOT, ReplayConfig(log=str(backend.log_dir)))
    detected = next(e for e in events if e["kind"] == "detected")
    rc = replay.calls[0]
    np.testing.assert_allclose(rc.q[rc.detect_index], detected["q_col"], atol=1e-9)
    np.testing.assert_allclose(rc.residual, rc.logged_residual, atol=1e-3)
    with pytest.raises(ValueError, match="not the logged one"):
        _run(replay, [Q0, _turn(0.5)])
    again = _run(replay, [Q0, _turn(0.6)])
    for field in ("contact", "failed_edge", "n_done", "q_col", "q_end"):
        np.testing.assert_allclose(np.asarray(getattr(again, field)), np.asarray(getattr(ex, field)),
                                   atol=1e-6, err_msg=field)
    assert again.signals.residual.shape == ex.signals.residual.shape
    with pytest.raises(ValueError, match="holds 1 executions"):
        _run(replay, [Q0, _turn(0.6)])


def test_free_motion_reaches_without_detection(emulator_with):
    emu, backend = emulator_with()
    ex = _run(backend, [Q0, _turn(0.3), _turn(0.5)])
    assert bool(ex.reached[0]) and not bool(ex.contact[0]) and int(ex.n_done[0]) == 2
    np.testing.assert_allclose(emu.snapshot()["q"], _turn(0.5), atol=6e-3)
    samples, _ = read_log(backend.log_dir)
    assert np.max(np.abs(samples["r"])) < 2.0  # thresholds are [6, 6, 4, 2, 2, 2] Nm


@pytest.mark.parametrize("fault,reasons", [("protective_stop", ("protective_stop",)),
                                           ("emergency_stop", ("emergency_stop",)),
                                           ("nan", ("nan",)),
                                           ("drop_connection", ("connection_lost", "watchdog"))])
def test_faults_stop_the_trial_and_keep_the_log(tmp_path, fault, reasons):
    # In a child process (fault_trial.py): a crash in ur-rtde's C++ client fails this case only.
    proc = subprocess.run([sys.executable, str(pathlib.Path(__file__).with_name("fault_trial.py")),
                           fault, str(tmp_path)], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, f"the trial process ended with {proc.returncode}:\n{proc.stderr[-3000:]}"
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["reason"] in reasons, out["message"]
    assert out["events"][-1] == "fault" and out["fault_reason"] == out["reason"]
    # The log holds every sample the backend received up to the fault: the logged ones and
    # the ones the client never saw (ur-rtde keeps only the latest) tile the controller's
    # timeline without a gap, and the last one is the fault's. The motion before the fault is
    # 1 s of wall time; on a loaded CPU the emulator's clock falls behind, so ask for 0.2 s.
    t = np.asarray(out["t"])
    summary = {k: v for k, v in out.items() if k != "t"} | {"n": len(t), "span": t[-1] - t[0]}
    assert t[-1] - t[0] > 0.2 and np.all(np.diff(t) > 0), summary
    assert len(t) + out["missed"] == round((t[-1] - t[0]) / out["dt"]) + 1, summary
    assert out["fault_t"] - t[-1] < 0.05 and out["q_finite"], summary
    if fault in ("protective_stop", "emergency_stop"):
        assert out["moved_after_s"] < 1e-3  # braked, and stays put
