"""The backend's link to the controller through ur-rtde: samples, motion commands, the
controller's watchdog, the program's lifetime and the stop.

    link = RTDELink(config)
    link.open_receive(); ...pre-flight...; link.open_control()
    link.start_program()        # the control script runs, its watchdog armed
    link.move(q)                # an asynchronous moveJ at the configured speed
    s = link.sample()           # the next new 500 Hz sample; kicks the watchdog
    report = link.stop(on_sample)   # stopJ, watch to rest, stopScript: what happened
    link.end_program()          # no program runs between executions

Sampling: ur-rtde's receive interface keeps only the latest sample; `sample` polls until the
controller's timestamp changes. No new sample within `config.watchdog_s` raises
LinkError("watchdog"); the link checks every sample for a dropped connection, a protective
or emergency stop, the control script stopping (the controller's watchdog, the pendant) and
non-finite values, and raises LinkError with the reason (`faults.FAULT_REASONS`).

The controller's watchdog: `start_program` calls setWatchdog(1 / controller_watchdog_s), which
makes the script run rtde_set_watchdog("input_int_register_0", f, "stop"): the controller
stops the program, and with it the arm, when no input package updates that register for
controller_watchdog_s. `sample` kicks it (kickWatchdog writes register 0) every quarter
period, so a dead or frozen client stops the arm within controller_watchdog_s plus the
controller's own stop. Between executions no program runs (`end_program`), so a client busy
planning for minutes needs no kicks and the arm cannot move.

After a dropped connection nothing more is sent: ur-rtde's client aborts the process writing
to a closed socket, and its reconnect loop corrupted the client's heap (issue 19); the
controller's watchdog stops the program instead.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from blindjax.hardware import protocol as rt
from blindjax.hardware.config import RTDEConfig

TORQUE_CONSTANT = np.array([10.0, 10.70, 8.46, 9.00, 9.48, 10.12])  # Nm/A, FACTS.md
OUTPUTS = ["timestamp", "actual_q", "actual_qd", "actual_current", "actual_current_as_torque",
           "target_moment", "safety_status_bits", "runtime_state", "robot_mode", "safety_mode",
           "speed_scaling", "target_speed_fraction", "payload", "payload_cog"]
"""The receive recipe: the signals, the state the link checks, what the pre-flight reads."""
PROGRAM_START_S = 5.0  # longest wait for an uploaded control script to run


class LinkError(Exception):
    """Something ended the motion: reason (`faults.FAULT_REASONS`), message, sample (the
    received sample that showed it, None if none)."""

    def __init__(self, reason: str, message: str, sample=None):
        super().__init__(f"{reason}: {message}")
        self.reason, self.message, self.sample = reason, message, sample


@dataclasses.dataclass(frozen=True)
class Sample:
    """One controller sample: t (s, its timestamp), q, qd, tau (6,), safety_bits,
    runtime_state."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    safety_bits: int
    runtime_state: int


@dataclasses.dataclass
class StopReport:
    """What the stop sequence did. stopj: 'sent', 'not sent: ...' or 'failed: ...';
    rest_after_s: controller seconds from the stop to the first sample at rest (None: no
    sample showed rest); stop_script: 'acknowledged' (the program stopped), 'sent' (no state
    seen yet), 'not sent: ...' or 'failed: ...'."""

    stopj: str
    rest_after_s: float | None = None
    stop_script: str = "not sent"

    def sentence(self) -> str:
        if self.stopj.startswith("not sent") and self.stop_script.startswith("not sent"):
            return f"no stop command sent ({self.stopj[len('not sent: '):]})"
        rest = ("the arm was at rest " f"{self.rest_after_s:.2f} s later" if self.rest_after_s is not None
                else "no sample showed the arm at rest")
        return f"stopJ {self.stopj}; {rest}; stopScript {self.stop_script}"

    def as_dict(self) -> dict:
        return dataclasses.asdict(self) | {"sentence": self.sentence()}


class RTDELink:
    """The ur-rtde interfaces of one backend (module docstring)."""

    def __init__(self, config: RTDEConfig):
        self.config = config
        self.recv = self.ctrl = None
        self.down = False  # the connection dropped: nothing more is sent
        self.missed = 0  # samples the client never saw (ur-rtde keeps only the latest)
        self._last_t = None
        self._gap_t = None  # where the next gap is counted from (None: not counted)
        self._last_kick = 0.0
        self.last: Sample | None = None

    # --- connection and program ----------------------------------------------------------
    def open_receive(self):
        import rtde_receive

        try:
            self.recv = rtde_receive.RTDEReceiveInterface(self.config.host, 500.0, OUTPUTS)
        except RuntimeError as err:
            raise ConnectionError(f"cannot connect to the controller at {self.config.host} "
                                  f"(robot.host / backend.host): {err}") from None

    def open_control(self):
        """The control interface; it uploads ur-rtde's control script."""
        import rtde_control

        try:
            self.ctrl = rtde_control.RTDEControlInterface(self.config.host)
        except RuntimeError as err:
            raise ConnectionError(f"the control interface at {self.config.host} refused: {err}") from None

    def connected(self) -> bool:
        return (not self.down and self.recv is not None and self.recv.isConnected()
                and (self.ctrl is None or self.ctrl.isConnected()))

    def program_running(self) -> bool:
        return int(self.recv.getRuntimeState()) == rt.RUNTIME_PLAYING

    def start_program(self) -> float:
        """Run the control script (uploaded again if it is not running) and arm the
        controller's watchdog; returns its period. LinkError('program_stopped') when the
        script does not start."""
        if not self.ctrl.isProgramRunning():
            self.ctrl.reuploadScript()
            deadline = time.monotonic() + PROGRAM_START_S
            while not (self.ctrl.isProgramRunning() and self.program_running()):
                if time.monotonic() > deadline:
                    raise LinkError("program_stopped", f"the control script did not start within "
                                    f"{PROGRAM_START_S} s (is the arm stopped or in Local mode?)")
                time.sleep(0.01)
        period = self.config.controller_watchdog_s
        if not self.ctrl.setWatchdog(1.0 / period):
            raise LinkError("program_stopped", "the control script did not arm its watchdog")
        self._last_kick = time.monotonic()
        return period

    def end_program(self) -> str:
        """stopScript: the program (and its watchdog) ends; 'acknowledged' when the controller
        reports it stopped."""
        if not self.connected():
            return "not sent: the connection is down"
        try:
            self.ctrl.stopScript()
        except RuntimeError as err:
            return f"failed: {err}"
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            if not self.program_running():
                return "acknowledged"
            time.sleep(0.005)
        return "sent"

    def close(self):
        for iface in (self.ctrl, self.recv):
            if iface is not None:
                try:
                    iface.disconnect()
                except RuntimeError:
                    pass
        self.ctrl = self.recv = None

    # --- motion --------------------------------------------------------------------------
    def move(self, q):
        """An asynchronous moveJ to q at the configured speed and acceleration."""
        cfg = self.config
        if not self.ctrl.moveJ([float(x) for x in q], cfg.joint_speed, cfg.joint_accel, True):
            if not self.connected():
                raise LinkError("connection_lost", "moveJ could not be sent: the connection dropped")
            if self.recv.isProtectiveStopped():
                raise LinkError("protective_stop", "the controller refused moveJ: protective stop")
            raise LinkError("program_stopped", "the control script did not accept moveJ")

    def sample(self, check: bool = True) -> Sample:
        """The next new sample (module docstring); with check=False only a dropped connection
        or the client-side watchdog raise (the stop sequence watches a faulted arm)."""
        r, deadline = self.recv, time.monotonic() + self.config.watchdog_s
        while True:
            if not r.isConnected():
                self.down = True
                raise LinkError("connection_lost", "the RTDE connection to the controller dropped")
            t = r.getTimestamp()
            if t != self._last_t:
                break
            if time.monotonic() > deadline:
                raise LinkError("watchdog", f"no new RTDE sample for {self.config.watchdog_s} s")
            time.sleep(0.0002)
        self._kick()
        if self._gap_t is not None and np.isfinite(t) and np.isfinite(self._gap_t):
            self.missed += max(int(round((t - self._gap_t) / 0.002)) - 1, 0)
        self._last_t = self._gap_t = t
        s = Sample(t=t, q=np.asarray(r.getActualQ()), qd=np.asarray(r.getActualQd()), tau=self._torque(),
                   safety_bits=int(r.getSafetyStatusBits()), runtime_state=int(r.getRuntimeState()))
        self.last = s
        if check:
            self._check(s)
        return s

    def reset_gap(self):
        """Count no missed samples up to the next one (a pause between executions is no gap)."""
        self._gap_t = None

    def _torque(self) -> np.ndarray:
        r, kind = self.recv, self.config.torque_signal
        if kind == "actual_current":
            return np.asarray(r.getActualCurrent()) * TORQUE_CONSTANT
        if kind == "actual_current_as_torque":
            return np.asarray(r.getActualCurrentAsTorque())
        return np.asarray(r.getTargetMoment())

    def _check(self, s: Sample):
        if s.safety_bits & rt.ESTOP_BITS:
            raise LinkError("emergency_stop", f"the controller reports an emergency stop "
                            f"(safety_status_bits {s.safety_bits:#x})", s)
        if s.safety_bits & rt.PROTECTIVE_BITS:
            raise LinkError("protective_stop", f"the controller reports a protective stop "
                            f"(safety_status_bits {s.safety_bits:#x})", s)
        if s.runtime_state != rt.RUNTIME_PLAYING:
            raise LinkError("program_stopped", "the control script stopped under the motion (runtime "
                            f"state {rt.RUNTIME_STATES.get(s.runtime_state, s.runtime_state)}: the "
                            "controller's watchdog, the pendant or a program error)", s)
        if not (np.isfinite(s.t) and np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.qd))
                and np.all(np.isfinite(s.tau))):
            raise LinkError("nan", f"non-finite signal at t = {s.t}: q {s.q.tolist()}, "
                            f"qd {s.qd.tolist()}, tau {s.tau.tolist()}", s)

    def _kick(self):
        now = time.monotonic()
        if self.ctrl is not None and now - self._last_kick > self.config.controller_watchdog_s / 4:
            self._last_kick = now
            self.ctrl.kickWatchdog()

    # --- the stop --------------------------------------------------------------------------
    def stop(self, on_sample, reason: str) -> StopReport:
        """Stop the arm: stopJ (asynchronous, at stop_decel), watch the samples to rest
        (each passed to `on_sample`, so the log keeps them), then stopScript. Nothing is sent
        over a dropped connection, and no stopJ to a controller that already stopped the arm
        (an emergency stop, a stopped program)."""
        if not self.connected():
            self.down = True
            return StopReport("not sent: the connection is down; the controller's watchdog stops "
                              "the program (stop the arm at the pendant)", stop_script="not sent: the connection is down")
        report = StopReport("sent")
        bits = self.last.safety_bits if self.last is not None else 0
        if reason == "emergency_stop" or bits & rt.ESTOP_BITS:
            report.stopj = "not sent: the emergency stop holds the arm"
        elif not self.program_running():
            report.stopj = "not sent: the control script is not running (the controller stopped the arm)"
        else:
            try:
                self.ctrl.stopJ(self.config.stop_decel, True)
            except RuntimeError as err:
                report.stopj = f"failed: {err}"
        report.rest_after_s = self._watch_to_rest(on_sample)
        report.stop_script = self.end_program()
        return report

    def _watch_to_rest(self, on_sample) -> float | None:
        """Controller seconds until a sample shows |q̇| < settle_speed (None: none did within
        the stop's own time and a second of margin)."""
        cfg = self.config
        t0 = self.last.t if self.last is not None else None
        limit = time.monotonic() + cfg.joint_speed / cfg.stop_decel + 1.0
        while time.monotonic() < limit:
            try:
                s = self.sample(check=False)
            except LinkError:
                return None
            on_sample(s)
            if not np.isfinite(s.t):  # a NaN timestamp cannot tell a new sample from an old one
                return None
            if np.all(np.isfinite(s.qd)) and np.max(np.abs(s.qd)) < cfg.settle_speed:
                return 0.0 if t0 is None or not np.isfinite(t0) else float(s.t - t0)
        return None


__all__ = ["LinkError", "OUTPUTS", "RTDELink", "Sample", "StopReport", "TORQUE_CONSTANT"]
