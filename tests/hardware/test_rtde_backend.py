"""backend=rtde through the real ur-rtde client against the emulator: limits refuse before any
command, each pre-flight mismatch is refused with no motion sent, a contact is detected,
stopped and retracted (the retract observed and logged), and every way out of a trial (a
fault, SIGINT, SIGTERM, a frozen client, a dropped connection) stops the arm with the log
holding every sample received."""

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
from blindjax.hardware.faults import PreflightRefused  # noqa: E402
from blindjax.hardware.limits import check_path  # noqa: E402
from blindjax.hardware.replay import ReplayBackend  # noqa: E402
from blindjax.hardware.rtde_backend import PathRefused, RTDEBackend, RTDEConfig  # noqa: E402
from blindjax.hardware.signal_log import read_log  # noqa: E402
from blindjax.robot import link_frames, ur10e  # noqa: E402
from blindjax.robot.tool import Tool  # noqa: E402
from blindjax.world.grid import VoxelGrid  # noqa: E402

pytestmark = pytest.mark.quiet_cpu  # the emulator runs in real time

Q0 = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
ROBOT = ur10e()
GRID = VoxelGrid.create([-1.0, -1.0, -0.2], [10, 10, 10], 0.2)
TEST_WATCHDOGS = {"watchdog_s": 0.25, "controller_watchdog_s": 0.25}  # as fault_trial.py's
MOTIONS = {"movej", "movel", "servoj", "speedj", "stopj", "stopl", "servo_stop", "speed_stop"}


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

    def make(boxes=(), **emulator):
        host = free_loopback_host()
        emu = EmulatorProcess(EmulatorConfig(host=host, q_start=tuple(Q0), **emulator), boxes=boxes).start()
        started.append(emu)
        backend = RTDEBackend(GRID, ROBOT, RTDEConfig(host=host, log_dir=str(tmp_path / "logs"),
                                                      **TEST_WATCHDOGS))
        started.append(backend)
        return emu, backend

    yield make
    for thing in reversed(started):  # the backend closes before its emulator goes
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


def test_check_path_workspace_matches_forward_kinematics():
    # Shoulder and elbow lowered: DH frame 3 (wrist 1) goes below the floor, frame 2 does not;
    # z from the DH closed form d1 + a2 sin(q2) + a3 sin(q2 + q3) (a2, a3 < 0).
    q = np.array([0.0, 1.2, 0.5, 0.0, 0.0, 0.0])
    z_wrist = 0.1807 - 0.6127 * np.sin(1.2) - 0.57155 * np.sin(1.7)
    assert 0.1807 - 0.6127 * np.sin(1.2) > -0.72 > z_wrist
    with pytest.raises(PathRefused, match=rf"DH frame 3's origin \[.*, {z_wrist:.3f}\]"):
        check_path(ROBOT, RTDEConfig(), np.stack([q, q]))
    check_path(ROBOT, RTDEConfig(workspace_lo=(-1.4, -1.4, -1.0)), np.stack([q, q]))
    # the TCP is checked too: at Q0 the flange (z 0.677 m) points down, every joint origin is
    # above z = 0.18 m, and a TCP 0.6 m out along the flange's z is at z = 0.077 m
    floor = RTDEConfig(workspace_lo=(-1.4, -1.4, 0.12))
    check_path(ROBOT, floor, np.stack([Q0, Q0]))
    with pytest.raises(PathRefused, match=r"the TCP \[-0.69\d, -0.17\d, 0.077\]"):
        check_path(ROBOT, floor, np.stack([Q0, Q0]), Tool(tcp=(0.0, 0.0, 0.6, 0.0, 0.0, 0.0)))


def test_each_preflight_mismatch_is_refused_with_no_motion_sent(emulator_with, tmp_path):
    emu, _ = emulator_with()
    host = emu.config.host
    declared = Tool(payload_kg=1.0, cog=(0.0, 0.0, 0.05), tcp=(0.0, 0.0, 0.12, 0.0, 0.0, 0.0))
    cases = [  # (what the controller reports, what is declared, what the refusal names)
        ({"robot_mode": 3}, Tool(), r"robot mode is POWER_OFF \(3\)"),
        ({"safety_mode": 2}, Tool(), r"safety mode is REDUCED \(2.*reduced"),
        ({"safety_mode": 5}, Tool(), r"safety mode is SAFEGUARD_STOP"),
        ({"remote_control": False}, Tool(), "not in Remote Control"),
        ({"speed_scaling": 0.0}, Tool(), r"speed scaling is 0.0, not in \(0, 1\]"),
        ({}, declared, r"payload is 0 kg, the scene declares 1 kg"),
        ({"payload_kg": 1.0, "payload_cog": [0.0, 0.0, 0.09]}, declared, "centre of gravity"),
        ({"payload_kg": 1.0, "payload_cog": [0.0, 0.0, 0.05]}, declared, r"TCP offset is \[0, 0, 0, 0, 0, 0\], the scene declares \[0, 0, 0.12"),
    ]
    for i, (report, tool, refusal) in enumerate(cases):
        emu.report(**{"robot_mode": 7, "safety_mode": 1, "remote_control": True, "speed_scaling": 1.0,
                      "payload_kg": 0.0, "payload_cog": [0, 0, 0]} | report)
        backend = RTDEBackend(GRID, ROBOT, RTDEConfig(host=host, log_dir=str(tmp_path / f"refused-{i}")))
        with pytest.raises(PreflightRefused, match=refusal):
            backend.connect(tool)
        backend.close()
        _, events = read_log(backend.log_dir)
        assert events[-1]["kind"] == "preflight" and not events[-1]["passed"], report
    commands = [c["name"] for c in emu.snapshot()["commands"]]
    assert not MOTIONS & set(commands), commands  # only the TCP reads and the script's stops
    assert commands == ["get_tcp_offset", "stop_script"]  # only the TCP case got that far


def test_contact_is_detected_stopped_and_retracted_under_observation(emulator_with):
    emu, backend = emulator_with(boxes=[_box_at_wrist(0.35)])
    ex = _run(backend, [Q0, _turn(0.6)])
    assert bool(ex.contact[0]) and not bool(ex.reached[0])
    assert int(ex.failed_edge[0]) == 0 and int(ex.n_done[0]) == 0
    assert 0.05 < float(ex.q_col[0, 0]) < 0.35  # stopped before the box's centre
    np.testing.assert_allclose(np.asarray(ex.q_end[0]), Q0, atol=1e-6)
    snap = emu.snapshot()
    np.testing.assert_allclose(snap["q"], Q0, atol=5e-3)  # the arm is back at the edge's start
    # pre-flight (TCP, script stopped), then one program: its watchdog, the edge, the stop,
    # the retract, and the program stopped again (none runs while the loop plans)
    assert [c["name"] for c in snap["commands"]] == ["get_tcp_offset", "stop_script", "set_watchdog",
                                                     "movej", "stopj", "movej", "stop_script"]
    np.testing.assert_allclose(snap["commands"][2]["args"][0], 1 / TEST_WATCHDOGS["controller_watchdog_s"])
    assert snap["runtime_state"] == 1 and not any(e["kind"] == "watchdog" for e in snap["events"])
    assert ex.signals.residual.shape == (1, 64, 6)
    assert np.max(np.abs(np.asarray(ex.signals.residual[0, :, 0]))) > 6.0  # base joint fired
    samples, events = read_log(backend.log_dir)
    kinds = [e["kind"] for e in events]
    assert kinds[:3] == ["preflight", "program_started", "call"]
    assert kinds.index("detected") < kinds.index("stopped") < kinds.index("retracted")
    # every received sample is logged: with the ones ur-rtde never showed they tile the time
    t = samples["t"]
    assert np.all(np.diff(t) > 0) and len(t) + backend.missed == round((t[-1] - t[0]) / 0.002) + 1
    # the retract is observed like the approach: sampled, residual logged, back below the
    # thresholds by its end, and it ends at the edge's start
    retract = samples["phase"] == "retract"
    assert retract.sum() > 10 and np.all(samples["edge"][retract] == 0)
    assert np.all(np.abs(samples["r"][retract][-20:]) < np.asarray(RTDEConfig().observer_threshold))
    np.testing.assert_allclose(samples["q"][retract][-1], Q0, atol=5e-3)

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
    np.testing.assert_allclose(float(again.exec_s[0]), float(ex.exec_s[0]), atol=0.01)
    assert again.signals.residual.shape == ex.signals.residual.shape
    with pytest.raises(ValueError, match="holds 1 executions"):
        _run(replay, [Q0, _turn(0.6)])


def test_free_motion_reaches_without_detection(emulator_with):
    emu, backend = emulator_with()
    ex = _run(backend, [Q0, _turn(0.3), _turn(0.5)])
    assert bool(ex.reached[0]) and not bool(ex.contact[0]) and int(ex.n_done[0]) == 2
    np.testing.assert_allclose(emu.snapshot()["q"], _turn(0.5), atol=6e-3)
    samples, _ = read_log(backend.log_dir)
    # below the thresholds [6, 6, 4, 2, 2, 2] Nm on every joint, with a margin
    assert np.all(np.max(np.abs(samples["r"]), 0) < 0.75 * np.asarray(RTDEConfig().observer_threshold))
    assert backend.stats == {"calls": 1, "contacts": 0, "exec_s": pytest.approx(float(ex.exec_s[0])),
                             "path_length": pytest.approx(float(ex.path_length[0]))}


def _fault_cases(tmp_path, *cases, timeout=420):
    """Run fault_trial.py's cases in one child process; {case: its JSON}."""
    proc = subprocess.run([sys.executable, str(pathlib.Path(__file__).with_name("fault_trial.py")),
                           str(tmp_path), *cases], capture_output=True, text=True, timeout=timeout)
    out = {}
    for line in proc.stdout.splitlines():
        if line.startswith("{"):
            row = json.loads(line)
            out[row["case"]] = row
    assert proc.returncode == 0 and set(out) == set(cases), \
        f"the trial process ended with {proc.returncode}:\n{proc.stderr[-3000:]}"
    return out


@pytest.fixture(scope="module")
def fault_runs(tmp_path_factory):
    return _fault_cases(tmp_path_factory.mktemp("faults"), "protective_stop", "emergency_stop", "nan",
                        "sigint", "sigterm", "freeze")


def _assert_log_holds_everything(out):
    """Every sample received up to the fault and through the stop is logged: with the ones
    the client never saw (ur-rtde keeps only the latest) they tile the controller's timeline
    without a gap. The motion before the fault is 1 s of wall time; on a loaded CPU the
    emulator's clock falls behind, so ask for 0.2 s."""
    t = np.asarray(out["t"], float)
    t = t[np.isfinite(t)]  # the nan fault's own samples carry a NaN timestamp
    summary = {k: v for k, v in out.items() if k not in ("t", "phase")} | {"n": len(t), "span": t[-1] - t[0]}
    assert t[-1] - t[0] > 0.2 and np.all(np.diff(t) > 0), summary
    assert len(t) + out["missed"] == round((t[-1] - t[0]) / out["dt"]) + 1, summary
    assert out["q_finite"], summary
    assert out["events"][-1] == "fault" and out["fault"]["reason"] == out["reason"], summary


# The fault cases share one child process (49 s, run alone): the slow tier.
@pytest.mark.slow
@pytest.mark.parametrize("case", ["protective_stop", "emergency_stop", "nan"])
def test_a_controller_fault_stops_the_trial_and_keeps_the_log(fault_runs, case):
    out = fault_runs[case]
    assert out["reason"] == case, out["message"]
    _assert_log_holds_everything(out)
    assert out["moved_after"] < 1e-3  # at rest, and stays put
    if case == "nan":  # the arm was still moving: the backend stopped it, blind (every
        # sample reads NaN, so none can show rest: the message says so), and the emulator's
        # own record shows the arm at rest after that stopJ
        assert out["stop"] == "stopJ sent; no sample showed the arm at rest; stopScript acknowledged"
        assert out["emulator_commands"][-2:] == ["stopj", "stop_script"]
        assert "at_rest" in [e["kind"] for e in out["emulator_events"]]
    else:  # the controller had stopped it: nothing to send but the script's end
        assert "stopJ not sent" in out["stop"] and "stopj" not in out["emulator_commands"]


@pytest.mark.slow
@pytest.mark.parametrize("case,reason", [("sigint", "interrupted"), ("sigterm", "terminated")])
def test_sigint_and_sigterm_mid_motion_stop_the_arm_within_its_braking_time(fault_runs, case, reason):
    out = fault_runs[case]
    assert out["reason"] == reason, out["message"]
    _assert_log_holds_everything(out)
    if any(e["kind"] == "watchdog" for e in out["emulator_events"]):
        # the loaded CPU starved the client past the controller's watchdog before the signal:
        # the controller had stopped the arm, and the backend said so instead of sending stopJ
        assert out["fault"]["stop"]["stopj"].startswith("not sent: the control script is not running")
    else:
        assert out["emulator_commands"][-2:] == ["stopj", "stop_script"]
        assert out["fault"]["stop"]["stop_script"] == "acknowledged"
    # from the signal to rest: the stop at 4 rad/s² from 0.3 rad/s takes 0.075 s; the rest is
    # the loaded CPU's delay in seeing it
    rest = out["fault"]["stop"]["rest_after_s"]
    assert rest is not None and rest < 0.6, out["stop"]
    assert out["moved_after"] < 1e-3 and out["runtime_state"] == 1


@pytest.mark.slow
def test_a_frozen_client_is_stopped_by_the_controllers_watchdog(fault_runs):
    out = fault_runs["freeze"]
    events = {e["kind"]: e for e in out["emulator_events"] if e["kind"] != "at_rest"} | {
        "at_rest": [e for e in out["emulator_events"] if e["kind"] == "at_rest"][-1]}
    period = TEST_WATCHDOGS["controller_watchdog_s"]
    # the controller's watchdog stopped the program a period after the last kick, and the
    # arm was at rest within its stop (0.3 rad/s at 4 rad/s²: 0.075 s), all in controller time
    assert events["watchdog"]["t"] - events["watchdog"]["last_update"] == pytest.approx(period, abs=0.01)
    assert events["program_stopped"]["reason"] == "watchdog" and events["program_stopped"]["speed"] > 0.1
    assert 0 < events["at_rest"]["t"] - events["watchdog"]["t"] < 0.2
    # the client, continued, ended the trial on the stopped program, or first on the gap in
    # its samples (its own watchdog) when the resumed receive thread had nothing new yet
    assert out["reason"] in ("program_stopped", "watchdog"), out["message"]
    assert "stopj" not in out["emulator_commands"]  # the controller had stopped the arm
    _assert_log_holds_everything(out)


def test_a_dropped_connection_sends_nothing_and_the_watchdog_stops_the_arm(tmp_path):
    # its own process: ur-rtde's client has aborted the process on a dropped connection
    out = _fault_cases(tmp_path, "drop_connection")["drop_connection"]
    assert out["reason"] in ("connection_lost", "watchdog"), out["message"]
    assert "no stop command sent" in out["stop"]
    _assert_log_holds_everything(out)
    events = [e["kind"] for e in out["emulator_events"]]
    assert "watchdog" in events and events[-1] == "at_rest"  # the controller stopped the arm
    watchdog = next(e for e in out["emulator_events"] if e["kind"] == "watchdog")
    assert watchdog["t"] - watchdog["last_update"] == pytest.approx(TEST_WATCHDOGS["controller_watchdog_s"], abs=0.01)
    assert out["moved_after"] < 1e-3  # and it stays put
