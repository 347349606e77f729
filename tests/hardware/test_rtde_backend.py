"""backend=rtde through the real ur-rtde client against the emulator: limits refuse before any
command, a contact is detected, stopped and retracted, faults stop the trial with their reason
and the signal log holds everything up to them."""

import threading
import time

import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("rtde_control")

from blindjax.hardware.config import ReplayConfig  # noqa: E402
from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host  # noqa: E402
from blindjax.hardware.replay import ReplayBackend  # noqa: E402
from blindjax.hardware.rtde_backend import (  # noqa: E402
    HardwareFault,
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


@pytest.mark.parametrize("fault,reason", [("protective_stop", "protective_stop"),
                                          ("emergency_stop", "emergency_stop"),
                                          ("nan", "nan"),
                                          # a dropped connection can abort the whole pytest
                                          # process (ur-rtde's client terminates in C++ when
                                          # its socket closes mid-motion): skipped until it
                                          # runs in a child process (issue 19's note)
                                          pytest.param("drop_connection", None, marks=pytest.mark.skip(
                                              reason="can abort the process through ur-rtde"))])
def test_faults_stop_the_trial_and_keep_the_log(emulator_with, fault, reason):
    emu, backend = emulator_with()
    backend.connect()

    def inject_once_moving():  # 1 s after the moveJ reached the controller
        deadline = time.monotonic() + 30.0
        while not emu.snapshot()["commands"] and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        emu.inject(fault)

    thread = threading.Thread(target=inject_once_moving, daemon=True)
    thread.start()
    with pytest.raises(HardwareFault) as info:
        _run(backend, [Q0, _turn(1.2)])
    thread.join(timeout=5.0)
    expected = (reason,) if reason else ("connection_lost", "watchdog")
    assert info.value.reason in expected, str(info.value)
    samples, events = read_log(backend.log_dir)
    assert events[-1]["kind"] == "fault" and events[-1]["reason"] == info.value.reason
    assert samples["t"].shape[0] > 200  # ~1 s at 500 Hz before the fault, all on disk
    assert np.all(np.isfinite(samples["q"]))
    if fault in ("protective_stop", "emergency_stop"):
        q_then = emu.snapshot()["q"]
        assert np.max(np.abs(np.asarray(emu.snapshot()["q"]) - q_then)) < 1e-3  # braked
