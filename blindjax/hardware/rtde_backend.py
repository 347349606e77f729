"""`backend=rtde`: the execution operator on a real UR10e (or the emulator) through ur-rtde.

One scene at a time (B = 1).

Connect first (`connect(tool)`, which the runner calls before anything is planned): the
receive interface, the pre-flight (`blindjax.hardware.preflight`: robot and safety mode,
Remote Control, no program running, speed scaling, payload; then, with ur-rtde's control
script running, the TCP), the observer compiled for the declared payload, SIGINT/SIGTERM
turned into exceptions (`stop_signals`). A failed check raises `PreflightRefused` before any
motion command; a wrong host fails here, not after the first plan.

Each call: the path is checked against the joint and workspace limits (`limits.check_path`:
a refused path raises `PathRefused` before any command); the control script starts with the
controller's watchdog armed (`rtde_link`); each edge runs as an asynchronous moveJ at the
configured speed (`RTDEConfig`, under the hard caps of `caps`) while every 500 Hz sample
feeds the momentum observer online and goes to the signal log. On a detection the arm is
stopped (stopJ), braked to rest (observed, logged), q_col is the configuration at the
detecting sample, the residual window (the last `window` samples, up to rest) is kept for
the contact filter, and the arm retracts to the edge's start: an observed motion like the
others, with a timeout, detection re-armed once the residual has fallen below the
thresholds for RETRACT_SETTLE_S (the arm starts the retract pressed on the obstacle; a new
contact on the way back is the fault retract_contact). Then the script stops: no program
runs while the loop plans.

Every way out of a call stops the arm where the connection allows: a fault
(`faults.FAULT_REASONS`), SIGINT or SIGTERM (`faults.Interrupted`), any exception. The stop is
stopJ, the samples watched to rest (logged), stopScript; the `HardwareFault`'s message and
the log's fault event say what was sent and whether the controller acknowledged it
(`rtde_link.StopReport`). A dead or frozen process stops the arm through the controller's
watchdog within `controller_watchdog_s`.

Torque signal (`torque_signal`):
  actual_current (default): measured motor currents × the UR10e's torque constants
    (FACTS.md). Present on every e-Series software version, and it is what the joint really
    delivered, contact included.
  actual_current_as_torque: the controller's own current→torque conversion (PolyScope
    ≥ 5.23 only; better constants where available).
  target_moment: the controller's commanded moment; it contains a contact only through the
    joint feedback loop's reaction, lagged and model-based, so it is kept for comparison.
  (No RTDE field named actual_joint_torques exists; getJointTorques() is a script round trip,
  too slow to poll at 500 Hz.)
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.contracts import Execution, JointSignals, observed_execution
from blindjax.hardware import preflight
from blindjax.hardware.config import MAX_HELD_SAMPLES, TORQUE_SIGNALS, RTDEConfig, observer_config
from blindjax.hardware.faults import (
    FAULT_REASONS,
    HardwareFault,
    Interrupted,
    PathRefused,
    PreflightRefused,
)
from blindjax.hardware.limits import check_path
from blindjax.hardware.rtde_link import LinkError, RTDELink, Sample, StopReport
from blindjax.hardware.signal_log import SignalLog
from blindjax.hardware.stop_signals import SignalGuard
from blindjax.robot.dynamics import arm_dynamics
from blindjax.robot.observer import ObserverConfig, observer_init, observer_step
from blindjax.robot.tool import Tool

RETRACT_SETTLE_S = 0.1
"""The retract's detection arms once every |r_j| has stayed below its threshold this long:
four time constants of the slowest observer joint (K = 40 1/s), so a residual that restarted
at 0 while the arm still presses on the obstacle has risen past the threshold first."""

_COMPILED: dict = {}


def _observer_functions(robot, observer: ObserverConfig, tool: Tool):
    """(start, advance) of the observer on the nominal arm carrying `tool`'s payload:
    start(x) is its state at rest before sample x = (q, q̇, τ) (3, 6); advance(state, x, n)
    takes sample x n times (the samples the client missed held at it). One dispatch per
    sample (one compilation of the step), jitted and compiled before anything moves (the first call compiles for seconds
    on the CPU: an unwarmed observer let the emulated arm push into a box for seconds
    undetected), cached per robot, settings and payload."""
    key = (robot.name, observer, tool.payload_kg, tool.cog)
    if key not in _COMPILED:
        dyn = arm_dynamics(robot, timestep=observer.dt, tool=tool)

        def take(state, x):
            return observer_step(dyn, observer, state, x[0], x[1], x[2])

        start = jax.jit(lambda x: observer_init(dyn, x[0], x[1]))
        advance = jax.jit(lambda state, x, n: jax.lax.fori_loop(0, n, lambda i, s: take(s, x), state))
        z = jnp.zeros((3, 6), jnp.float32)
        jax.block_until_ready(advance(start(z), z, jnp.int32(2)))
        _COMPILED[key] = (start, advance)
    return _COMPILED[key]


@contextlib.contextmanager
def _no_gc_pauses():
    """Python's cyclic garbage collector off while a motion runs: a full collection over the
    heap JAX builds paused the 500 Hz loop for up to ~0.5 s on the loaded 2-core CPU (longer
    than the controller's watchdog); reference counting still frees everything acyclic."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class RTDEBackend:
    """`backend=rtde` (module docstring). `log_dir` is this instance's log directory;
    `readings` the pre-flight's; `fault` the HardwareFault that ended the trial (None);
    `stats` {calls, contacts, exec_s, path_length} of the executions so far."""

    name = "rtde"
    records_signals = True
    iteration_overhead_s = 0.0

    def __init__(self, grid, robot, config: RTDEConfig | None = None):
        config = RTDEConfig() if config is None else config
        self.grid, self.robot, self.config = grid, robot, config
        self.observer = observer_config(config)
        self.tool: Tool | None = None
        self.log_dir = pathlib.Path(config.log_dir) / time.strftime("trial-%Y%m%d-%H%M%S")
        n = 0
        while self.log_dir.exists():
            n += 1
            self.log_dir = self.log_dir.with_name(self.log_dir.name.split("+")[0] + f"+{n}")
        self.log: SignalLog | None = None
        self.link = RTDELink(config)
        self.guard = SignalGuard()
        self.readings: preflight.Readings | None = None
        self.fault: HardwareFault | None = None
        self.stats = {"calls": 0, "contacts": 0, "exec_s": 0.0, "path_length": 0.0}
        self._call = 0
        self._obs_t = None
        self._state = None  # the observer's state while a motion runs
        self.restarts = 0  # observer restarts after gaps longer than MAX_HELD_SAMPLES
        self._connected = False

    @property
    def missed(self) -> int:
        """Samples the client did not see (ur-rtde keeps only the latest)."""
        return self.link.missed

    def world_of(self, scenes):
        del scenes  # the real world is its own world
        return None

    # --- connection and pre-flight -----------------------------------------------------------
    def connect(self, tool: Tool | None = None):
        """Connect, run the pre-flight against `tool` (default: a bare flange), compile the
        observer for its payload, install the signal handlers. Idempotent; PreflightRefused or
        ConnectionError when the arm must not move."""
        tool = Tool() if tool is None else tool
        if self._connected:
            if tool != self.tool:
                raise ValueError(f"backend=rtde is connected for {self.tool}, not {tool}")
            return
        self.tool = tool
        cfg = self.config
        if self.log is None:
            self.log = SignalLog(self.log_dir, meta={"host": cfg.host, "config": dataclasses.asdict(cfg),
                                                     "tool": dataclasses.asdict(tool)})
        link = self.link
        try:
            link.open_receive()
            remote, answer = preflight.remote_control(cfg.host)
            readings = preflight.read_receive(link.recv, remote, answer)
            self._refuse_unless_ok(readings)
            link.open_control()  # uploads ur-rtde's control script: no motion
            readings = dataclasses.replace(readings, tcp=tuple(float(x) for x in link.ctrl.getTCPOffset()))
            self._refuse_unless_ok(readings)
        except BaseException:
            self._disconnect()
            raise
        link.end_program()  # no program runs until the first execution
        self.readings = readings
        self.log.event(0, link.recv.getTimestamp(), "preflight", passed=True, **readings.as_dict())
        self._start, self._advance = _observer_functions(self.robot, self.observer, tool)
        self.guard.install()
        self._connected = True

    def _refuse_unless_ok(self, readings: preflight.Readings):
        failed = preflight.failed_checks(readings, self.tool)
        if failed:
            self.log.event(0, 0.0, "preflight", passed=False, failed=failed, **readings.as_dict())
            self.log.flush()
            raise PreflightRefused(self.config.host, failed)

    def _disconnect(self):
        if self.link.ctrl is not None and self.link.connected():
            self.link.end_program()
        self.link.close()

    def close(self):
        """Stop the control script and disconnect (nothing is sent after a dropped
        connection), restore the signal handlers, flush and close the log."""
        try:
            self._disconnect()
        finally:
            self.guard.restore()
            self._connected = False
            if self.log is not None:
                self.log.close()

    def summary(self) -> dict:
        """What the job directory records: the log's path, the host, the declared tool, the
        pre-flight readings, the fault (None) and the executions' totals."""
        fault = None if self.fault is None else {"reason": self.fault.reason, "message": self.fault.message,
                                                 "stop": self.fault.stop}
        return {"log_dir": str(self.log_dir.resolve()), "host": self.config.host,
                "tool": None if self.tool is None else dataclasses.asdict(self.tool),
                "preflight": None if self.readings is None else self.readings.as_dict(),
                "fault": fault, "stats": dict(self.stats)}

    def record_interrupt(self, err: BaseException):
        """Log an interrupt that came between executions (no motion in flight: the arm is at
        rest and no program runs), unless a call already logged it."""
        if self.log is not None and not getattr(err, "logged", False):
            reason = getattr(err, "reason", "interrupted")
            t = self.link.last.t if self.link.last is not None else 0.0
            err.stop = "no stop needed: no motion was in flight (between executions, no program running)"
            self.log.event(self._call, t, "fault", reason=reason, message=str(err) or reason, stop=err.stop)
            self.log.flush()
            err.logged = True

    # --- execution -----------------------------------------------------------------------
    def __call__(self, paths, n_vertices, world, keys) -> Execution:
        del world, keys
        paths = np.asarray(paths)
        if paths.ndim != 3 or paths.shape[0] != 1:
            raise ValueError(f"backend=rtde runs one scene at a time (a real arm is not batched): "
                             f"paths must be (1, L, 6), got {paths.shape}")
        n = int(np.asarray(n_vertices).reshape(-1)[0])
        path = check_path(self.robot, self.config, paths[0, :max(n, 1)], self.tool)
        self.connect(self.tool)
        if self.fault is not None:
            raise HardwareFault(self.fault.reason, "the trial already ended on this fault; "
                                "nothing was sent", log_dir=self.log_dir)
        self._call += 1
        with _no_gc_pauses(), self._stop_on_every_way_out():
            self.link.reset_gap()
            self.link.start_program()
            self.log.event(self._call, self._t(), "program_started",
                           watchdog_s=self.config.controller_watchdog_s)
            ex = self._execute(path)  # ends the program after its last motion
        self.stats["calls"] += 1
        self.stats["contacts"] += int(ex.contact)
        self.stats["exec_s"] += float(ex.exec_s)
        self.stats["path_length"] += float(ex.path_length)
        return jax.tree.map(lambda x: jnp.asarray(x)[None], ex)

    def _t(self) -> float:
        return self.link.last.t if self.link.last is not None else 0.0

    @contextlib.contextmanager
    def _stop_on_every_way_out(self):
        """Stop the arm on any exception or signal while a motion may be in flight."""
        try:
            yield
        except HardwareFault:
            raise  # `_fault` stopped, logged and recorded it
        except LinkError as err:
            self._fault(err.reason, err.message)
        except PathRefused:
            self.log.event(self._call, self._t(), "program_stopped", ack=self.link.end_program())
            self.log.flush()
            raise
        except BaseException as err:  # Interrupted, KeyboardInterrupt, any error in blindjax
            reason = getattr(err, "reason", "interrupted" if isinstance(err, KeyboardInterrupt) else "error")
            message = str(err) or type(err).__name__
            if isinstance(err, KeyboardInterrupt):
                report = self._stop_and_log(reason, message)
                err.stop, err.log_dir, err.logged = report.sentence(), self.log_dir, True
                if not isinstance(err, Interrupted):
                    err.reason = reason
                raise
            self._fault("error", f"{type(err).__name__}: {message}", cause=err)

    def _stop_and_log(self, reason: str, message: str) -> StopReport:
        with self.guard.deferred():
            self._log_unlogged_sample()
            report = self.link.stop(lambda s: self._take_raw(s, "stop"), reason)
            self.log.event(self._call, self._t(), "fault", reason=reason, message=message,
                           stop=report.as_dict(), missed=self.missed, pending_signals=self.guard.pending)
            self.log.flush()
        return report

    def _log_unlogged_sample(self):
        """Log the last sample received if it is not in the log yet: the one that showed a
        fault (the link's check raised before it was logged), or the one being observed when
        a signal arrived."""
        last, logged_t = self.link.last, self.log.last_sample_t()
        if last is not None and not (logged_t is not None and last.t <= logged_t):
            self._take_raw(last, "stop")

    def _fault(self, reason: str, message: str, cause=None):
        """Stop the arm where the connection allows, log and raise HardwareFault(reason)."""
        report = self._stop_and_log(reason, message)
        self.fault = HardwareFault(reason, message, report.sentence(), self.log_dir)
        raise self.fault from cause

    def _execute(self, path: np.ndarray) -> Execution:
        cfg, log, call = self.config, self.log, self._call
        first = self.link.sample()
        self._take_raw(first, "start")
        t0, q_now = first.t, first.q
        log.event(call, t0, "call", path=path.tolist())
        if np.max(np.abs(q_now - path[0])) > 10 * cfg.goal_tolerance:
            log.event(call, t0, "refused", reason="not at the path's start", q=q_now.tolist())
            raise PathRefused(f"the arm is at {np.round(q_now, 4).tolist()}, not at the path's start "
                              f"{np.round(path[0], 4).tolist()}")
        hist: list[tuple] = []
        visited = [q_now]
        contact, q_col, n_done, failed = False, path[-1], len(path) - 1, -1
        for e in range(len(path) - 1):
            hit = self._move(path[e + 1], e, "move", hist, visited)
            if hit is not None:
                contact, q_col, failed, n_done = True, hit[0], e, e
                log.event(call, self._t(), "detected", edge=e, q_col=q_col.tolist(), residual=hit[1].tolist())
                break
            log.event(call, self._t(), "edge_done", edge=e)
        if contact:
            self._brake(failed, hist, visited)
            window = hist[-cfg.window:]
            self._move(path[failed], failed, "retract", hist, visited)
            log.event(call, self._t(), "retracted", q=self.link.last.q.tolist())
            q_end = path[failed]
        else:
            window = hist[-cfg.window:]
            q_end = path[-1]
            log.event(call, self._t(), "reached")
        log.event(call, self._t(), "missed_samples", total=self.missed, observer_restarts=self.restarts)
        # no program runs, and no watchdog waits for kicks, while the record is computed
        log.event(call, self._t(), "program_stopped", ack=self.link.end_program())
        log.flush()
        moved = float(sum(np.linalg.norm(b - a) for a, b in zip(visited, visited[1:])))
        return self._record(path, contact, n_done, failed, q_col, q_end, self._t() - t0, moved, window)

    def _move(self, target, edge: int, phase: str, hist, visited):
        """One observed asynchronous moveJ to `target`: every sample observed, logged and kept.
        phase 'move': returns (q, residual) at the detecting sample, None on arrival. phase
        'retract': starts from the braked observer state, detection re-armed after
        RETRACT_SETTLE_S below the thresholds (a detection then is the fault
        retract_contact); returns None on arrival. Past edge_timeout_s: the fault timeout."""
        cfg = self.config
        self.link.move(target)
        self.log.event(self._call, self._t(), "moveJ", edge=edge, phase=phase, target=np.asarray(target).tolist())
        if phase == "move":
            self._state, self._obs_t = None, None
        thr = np.asarray(self.observer.threshold)
        quiet_since = None
        t_start = time.monotonic()
        while True:
            s = self.link.sample()
            res = self._take(s, edge, phase, hist)
            visited.append(s.q)
            if phase == "move" and bool(self._state.detected):
                return s.q, res
            if phase == "retract":
                quiet = bool(np.all(np.abs(res) < thr))
                if quiet and quiet_since is None:
                    quiet_since = s.t
                armed = quiet_since is not None and s.t - quiet_since >= RETRACT_SETTLE_S
                if armed and not quiet:
                    raise LinkError("retract_contact", f"the observer fired while retracting to vertex "
                                    f"{edge} (residual {np.round(res, 2).tolist()} Nm)")
                if not quiet:
                    quiet_since = None
            if np.max(np.abs(s.q - target)) < cfg.goal_tolerance and np.max(np.abs(s.qd)) < cfg.settle_speed:
                return None
            if time.monotonic() - t_start > cfg.edge_timeout_s:
                raise LinkError("timeout", f"the {phase} to vertex {edge + (phase == 'move')} did not "
                                f"finish within {cfg.edge_timeout_s} s")

    def _brake(self, edge: int, hist, visited):
        """stopJ after a detection, observed and logged to rest (the window ends at rest)."""
        cfg = self.config
        self.link.ctrl.stopJ(cfg.stop_decel, True)
        t_start = time.monotonic()
        while True:
            s = self.link.sample()
            self._take(s, edge, "brake", hist)
            visited.append(s.q)
            if np.max(np.abs(s.qd)) < cfg.settle_speed:
                break
            if time.monotonic() - t_start > cfg.edge_timeout_s:
                raise LinkError("timeout", f"the arm did not come to rest within {cfg.edge_timeout_s} s "
                                "of the stop")
        self.log.event(self._call, s.t, "stopped", q=s.q.tolist())

    # --- observing and logging ------------------------------------------------------------
    def _observe(self, s: Sample):
        """The observer advanced to sample s; up to MAX_HELD_SAMPLES samples the client missed
        (ur-rtde keeps only the latest) are held at this one, so the integral keeps the
        controller's dt; after a longer gap (or at a motion's start) it restarts here."""
        x = np.stack([s.q, s.qd, s.tau]).astype(np.float32)
        steps = 1 if self._obs_t is None else max(1, int(round((s.t - self._obs_t) / self.observer.dt)))
        self._obs_t = s.t
        if self._state is None or steps - 1 > MAX_HELD_SAMPLES:
            self.restarts += self._state is not None
            self._state = self._advance(self._start(x), x, np.int32(1))
        else:
            self._state = self._advance(self._state, x, np.int32(steps))

    def _take(self, s: Sample, edge: int, phase: str, hist) -> np.ndarray:
        """Observe one sample, log it and keep it in `hist`; returns the residual."""
        self._observe(s)
        res = np.asarray(self._state.residual)
        self.log.sample(self._call, edge, phase, s.t, s.q, s.qd, s.tau, res)
        hist.append((s.t, s.q, s.qd, s.tau, res))
        return res

    def _take_raw(self, s: Sample, phase: str):
        """Log a sample outside an observed motion (before the first moveJ, the stop
        sequence; the residual is the running observer's last, 0 before any)."""
        res = np.asarray(self._state.residual) if self._state is not None else np.zeros(6)
        self.log.sample(self._call, -1, phase, s.t, s.q, s.qd, s.tau, res)

    def _record(self, path, contact, n_done, failed, q_col, q_end, exec_s, moved, window):
        cols = [np.stack(col) for col in zip(*window)] if window else [np.zeros((0,))] * 5
        return observed_execution(
            self.grid, self.robot, path, contact=contact, n_done=n_done, failed_edge=failed,
            q_col=q_col, q_end=q_end, exec_s=exec_s, path_length=moved,
            signals=JointSignals.of_samples(*cols))


__all__ = ["FAULT_REASONS", "HardwareFault", "PathRefused", "PreflightRefused", "RTDEBackend",
           "RTDEConfig", "TORQUE_SIGNALS", "check_path"]
