"""`backend=rtde`: the execution operator on a real UR10e (or the emulator) through ur-rtde.

One scene at a time (B = 1). For each call: the path is checked against the joint, velocity
and workspace limits (`check_path`: a refused path raises `PathRefused` before any command is
sent); then each edge runs as an asynchronous moveJ at the configured cautious speed while the
receive interface's samples (500 Hz on e-Series) feed the momentum observer online. On a
detection the arm is stopped (stopJ), q_col is the configuration at the detecting sample,
the residual window (the last `window` samples, up to rest) is kept for the contact filter
(the loop's `contact=cpf` stage reads it from `Execution.signals`), and the arm retracts to
the edge's start with a blocking moveJ. Every sample and event goes to the `SignalLog`.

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

Faults end the trial with `HardwareFault(reason)` after stopping the arm where the
connection allows: protective_stop, emergency_stop, connection_lost, watchdog (no new sample
within `watchdog_s`), nan (a non-finite signal), timeout (an edge ran past `edge_timeout_s`).
"""

from __future__ import annotations

import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.hardware.config import MAX_HELD_SAMPLES, TORQUE_SIGNALS, RTDEConfig, observer_config
from blindjax.hardware.signal_log import SignalLog
from blindjax.robot import link_frames
from blindjax.robot.dynamics import arm_dynamics
from blindjax.robot.observer import ObserverConfig, observer_init, observer_step
from blindjax.sim.execution import Execution, JointSignals, observed_execution

TORQUE_CONSTANT = np.array([10.0, 10.70, 8.46, 9.00, 9.48, 10.12])  # Nm/A, FACTS.md
FAULT_REASONS = ("protective_stop", "emergency_stop", "connection_lost", "watchdog", "nan", "timeout")
# safety_status_bits (RTDE guide): bit 2 protective stop, bits 5-7 system/robot/any e-stop.
_PROTECTIVE, _ESTOP = 1 << 2, (1 << 5) | (1 << 6) | (1 << 7)


class PathRefused(ValueError):
    """A path outside the joint, velocity or workspace limits; nothing was sent."""


class HardwareFault(RuntimeError):
    """The trial ended on a fault; `reason` is one of FAULT_REASONS, `log_dir` the trial log."""

    def __init__(self, reason: str, message: str, log_dir=None):
        super().__init__(f"{reason}: {message}" + (f" (signal log: {log_dir})" if log_dir else ""))
        self.reason, self.log_dir = reason, log_dir


def check_path(robot, config: RTDEConfig, path) -> np.ndarray:
    """The path (L, 6) as float64 if every vertex is within the joint limits, the speed within
    the velocity limits and every joint origin along every edge within the workspace; else
    PathRefused naming the vertex, joint or sample and the limit."""
    path = np.asarray(path, np.float64)
    if path.ndim != 2 or path.shape[1] != 6 or len(path) < 1:
        raise PathRefused(f"path must have shape (L, 6), got {path.shape}")
    if not np.all(np.isfinite(path)):
        raise PathRefused(f"path has a non-finite value at {np.argwhere(~np.isfinite(path))[0].tolist()}")
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    bad = np.argwhere((path < lo - 1e-9) | (path > hi + 1e-9))
    if len(bad):
        i, j = bad[0]
        raise PathRefused(f"vertex {i} joint {j + 1}: q = {path[i, j]:.4f} rad is outside the joint "
                          f"limits [{lo[j]:.4f}, {hi[j]:.4f}]")
    v_max = np.asarray(robot.v_max, np.float64)
    if config.joint_speed > v_max.min():
        raise PathRefused(f"joint_speed {config.joint_speed} rad/s exceeds the slowest joint's limit "
                          f"{v_max.min():.3f} rad/s")
    if len(path) > 1:
        t = np.linspace(0.0, 1.0, config.check_samples)
        qs = path[:-1, None] + t[None, :, None] * (path[1:] - path[:-1])[:, None]
        origins = np.asarray(link_frames(robot, jnp.asarray(qs, jnp.float32)))[..., 1:, :3, 3]
        wlo, whi = np.asarray(config.workspace_lo), np.asarray(config.workspace_hi)
        outside = np.any((origins < wlo) | (origins > whi), -1)
        outside |= np.linalg.norm(origins[..., :2], axis=-1) > config.max_reach
        bad = np.argwhere(outside)
        if len(bad):
            e, s, k = bad[0]
            raise PathRefused(f"edge {e} (sample {s}/{config.check_samples - 1}): DH frame {k + 1}'s origin "
                              f"[{', '.join(f'{v:.3f}' for v in origins[e, s, k])}] m leaves the workspace "
                              f"{list(config.workspace_lo)}..{list(config.workspace_hi)} "
                              f"(reach {config.max_reach} m)")
    return path


OUTPUTS = ["timestamp", "actual_q", "actual_qd", "actual_current", "actual_current_as_torque",
           "target_moment", "safety_status_bits", "runtime_state"]


_COMPILED: dict = {}


def _observer_functions(robot, observer: ObserverConfig):
    """(init, step) of the observer on the nominal arm, jitted and compiled before anything
    moves (the first call compiles for seconds on the CPU: an unwarmed observer let the
    emulated arm push into a box for seconds undetected), cached per robot and settings."""
    key = (robot.name, observer)
    if key not in _COMPILED:
        dyn = arm_dynamics(robot, timestep=observer.dt)
        step = jax.jit(lambda s, q, qd, tau: observer_step(dyn, observer, s, q, qd, tau))
        init = jax.jit(lambda q, qd: observer_init(dyn, q, qd))
        z = jnp.zeros(6, jnp.float32)
        jax.block_until_ready(step(init(z, z), z, z, z))
        _COMPILED[key] = (init, step)
    return _COMPILED[key]


class RTDEBackend:
    """`backend=rtde` (module docstring). Connects on the first call; `close()` disconnects.
    `log_dir` is this instance's log directory."""

    name = "rtde"
    records_signals = True
    iteration_overhead_s = 0.0

    def __init__(self, grid, robot, config: RTDEConfig | None = None):
        config = RTDEConfig() if config is None else config
        self.grid, self.robot, self.config = grid, robot, config
        self.observer = observer_config(config)
        self._init, self._observe_jit = _observer_functions(robot, self.observer)
        self._obs_t = None
        self.log_dir = pathlib.Path(config.log_dir) / time.strftime("trial-%Y%m%d-%H%M%S")
        n = 0
        while self.log_dir.exists():
            n += 1
            self.log_dir = self.log_dir.with_name(self.log_dir.name.split("+")[0] + f"+{n}")
        self.log: SignalLog | None = None
        self._recv = self._ctrl = None
        self._call = 0
        self._last_t = self._good_t = None
        self._link_down = False  # set by a fault on a dropped connection
        self.missed = 0  # samples the client did not see
        self.restarts = 0  # observer restarts after gaps longer than MAX_HELD_SAMPLES

    def world_of(self, scenes):
        del scenes  # the real world is its own world
        return None

    # --- connection --------------------------------------------------------------------
    def connect(self):
        import rtde_control
        import rtde_receive

        if self.log is None:
            self.log = SignalLog(self.log_dir)
        if self._recv is None:
            self._recv = rtde_receive.RTDEReceiveInterface(self.config.host, 500.0, OUTPUTS)
        if self._ctrl is None:
            self._ctrl = rtde_control.RTDEControlInterface(self.config.host)

    def close(self):
        """Stop the control script and disconnect; after a dropped connection nothing is sent
        (`_fault`), only the client objects are released."""
        for iface in (self._ctrl, self._recv):
            if iface is not None:
                try:
                    if iface is self._ctrl and not self._link_down:
                        iface.stopScript()
                    iface.disconnect()
                except RuntimeError:
                    pass
        self._ctrl = self._recv = None
        if self.log is not None:
            self.log.close()

    # --- samples and faults --------------------------------------------------------------
    def _sample(self):
        """The next new sample (t, q, qd, tau) or HardwareFault after stopping."""
        r, deadline = self._recv, time.monotonic() + self.config.watchdog_s
        while True:
            if not r.isConnected():
                self._fault("connection_lost", "the RTDE connection to the controller dropped")
            t = r.getTimestamp()
            if t != self._last_t:
                break
            if time.monotonic() > deadline:
                self._fault("watchdog", f"no new RTDE sample for {self.config.watchdog_s} s")
            time.sleep(0.0002)
        self._last_t = t
        q, qd = np.asarray(r.getActualQ()), np.asarray(r.getActualQd())
        if self.config.torque_signal == "actual_current":
            tau = np.asarray(r.getActualCurrent()) * TORQUE_CONSTANT
        elif self.config.torque_signal == "actual_current_as_torque":
            tau = np.asarray(r.getActualCurrentAsTorque())
        else:
            tau = np.asarray(r.getTargetMoment())
        bits = int(r.getSafetyStatusBits())
        if bits & _ESTOP:
            self._fault("emergency_stop", f"the controller reports an emergency stop (safety_status_bits {bits:#x})")
        if bits & _PROTECTIVE:
            self._fault("protective_stop", f"the controller reports a protective stop (safety_status_bits {bits:#x})")
        if not (np.isfinite(t) and np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(tau))):
            self._fault("nan", f"non-finite signal at t = {t}: q {q.tolist()}, qd {qd.tolist()}, tau {tau.tolist()}")
        self._good_t = t
        return t, q, qd, tau

    def _fault(self, reason: str, message: str):
        stopped = "arm stopped"
        try:
            # No stop command over a dropped connection: ur-rtde's client aborts the process
            # (a C++ exception outside Python) when it writes to a closed socket.
            if reason in ("connection_lost", "watchdog") and (
                    self._ctrl is None or not self._ctrl.isConnected() or not self._recv.isConnected()):
                self._link_down = True
                stopped = ("no stop command sent: the connection is down; the controller finishes or "
                           "aborts its current command on its own (stop the arm at the pendant)")
            elif self._ctrl is not None and reason not in ("emergency_stop",):
                self._ctrl.stopJ(self.config.stop_decel, True)
        except RuntimeError as err:
            stopped = f"stop command failed: {err}"
        # stamped with the last good sample's time (a NaN fault's own timestamp may be NaN)
        self.log.event(self._call, float(self._good_t or 0.0), "fault", reason=reason, message=message,
                       stop=stopped)
        self.log.flush()
        raise HardwareFault(reason, f"{message}; {stopped}", self.log_dir)

    def _observe(self, state, t, q, qd, tau):
        """The observer advanced to sample t; up to MAX_HELD_SAMPLES samples the client missed
        (ur-rtde keeps only the latest) are held at this one, so the integral keeps the
        controller's dt; after a longer gap the observer restarts here."""
        dt = self.observer.dt
        steps = 1 if self._obs_t is None else max(1, int(round((t - self._obs_t) / dt)))
        self._obs_t = t
        args = [jnp.asarray(x, jnp.float32) for x in (q, qd, tau)]
        self.missed += steps - 1
        if steps - 1 > MAX_HELD_SAMPLES:
            self.restarts += 1
            return self._observe_jit(self._init(args[0], args[1]), *args)  # as at an edge's start
        for _ in range(steps):
            state = self._observe_jit(state, *args)
        return state

    # --- execution -----------------------------------------------------------------------
    def __call__(self, paths, n_vertices, world, keys) -> Execution:
        del world, keys
        paths = np.asarray(paths)
        if paths.ndim != 3 or paths.shape[0] != 1:
            raise ValueError(f"backend=rtde runs one scene at a time (a real arm is not batched): "
                             f"paths must be (1, L, 6), got {paths.shape}")
        n = int(np.asarray(n_vertices).reshape(-1)[0])
        path = check_path(self.robot, self.config, paths[0, :max(n, 1)])
        self.connect()
        self._call += 1
        ex = self._execute(path)
        return jax.tree.map(lambda x: jnp.asarray(x)[None], ex)

    def _execute(self, path: np.ndarray) -> Execution:
        cfg, log, call = self.config, self.log, self._call
        t0, q_now, _, _ = self._sample()
        log.event(call, t0, "call", path=path.tolist())
        if np.max(np.abs(q_now - path[0])) > 10 * cfg.goal_tolerance:
            log.event(call, t0, "refused", reason="not at the path's start", q=q_now.tolist())
            raise PathRefused(f"the arm is at {np.round(q_now, 4).tolist()}, not at the path's start "
                              f"{np.round(path[0], 4).tolist()}")
        hist: list[tuple] = []
        contact, q_col, n_done, failed = False, path[-1], len(path) - 1, -1
        for e in range(len(path) - 1):
            target = path[e + 1]
            if not self._ctrl.moveJ(target.tolist(), cfg.joint_speed, cfg.joint_accel, True):
                self._fault("protective_stop" if self._recv.isProtectiveStopped() else "connection_lost",
                            f"moveJ to vertex {e + 1} was not accepted by the control script")
            log.event(call, self._last_t, "moveJ", edge=e, target=target.tolist())
            t, q, qd, tau = self._sample()
            state = self._init(jnp.asarray(q, jnp.float32), jnp.asarray(qd, jnp.float32))
            self._obs_t = None
            t_start = time.monotonic()
            while True:
                state, res = self._take(state, hist, e, t, q, qd, tau)
                if bool(state.detected):
                    contact, q_col, failed, n_done = True, q, e, e
                    break
                if np.max(np.abs(q - target)) < cfg.goal_tolerance and np.max(np.abs(qd)) < cfg.settle_speed:
                    break
                if time.monotonic() - t_start > cfg.edge_timeout_s:
                    self._fault("timeout", f"edge {e} did not finish within {cfg.edge_timeout_s} s")
                t, q, qd, tau = self._sample()
            if contact:
                break
            log.event(call, t, "edge_done", edge=e)
        if contact:
            log.event(call, t, "detected", edge=failed, q_col=q_col.tolist(), residual=res.tolist())
            self._ctrl.stopJ(cfg.stop_decel, True)
            while True:  # brake to rest, still logging (the window ends at rest)
                t, q, qd, tau = self._sample()
                state, res = self._take(state, hist, failed, t, q, qd, tau)
                if np.max(np.abs(qd)) < cfg.settle_speed:
                    break
            log.event(call, t, "stopped", q=q.tolist())
            window = hist[-cfg.window:]
            start = path[failed]
            if not self._ctrl.moveJ(start.tolist(), cfg.joint_speed, cfg.joint_accel, False):
                self._fault("protective_stop" if self._recv.isProtectiveStopped() else "connection_lost",
                            "the retract moveJ was not completed")
            t, q, _, _ = self._sample()
            log.event(call, t, "retracted", q=q.tolist())
            q_end = start
        else:
            window = hist[-cfg.window:] if hist else []
            q_end = path[-1]
            log.event(call, t, "reached")
        log.event(call, t, "missed_samples", total=self.missed, observer_restarts=self.restarts)
        log.flush()
        visited = [q_now] + [h[1] for h in hist] + ([q] if contact else [])
        moved = 0.0  # joint-space length of every sample step, the retract included
        for a, b in zip(visited, visited[1:]):
            moved += float(np.linalg.norm(b - a))
        return self._record(path, contact, n_done, failed, q_col, q_end, t - t0, moved, window)

    def _take(self, state, hist, edge, t, q, qd, tau):
        """Observe one sample, log it and keep it in `hist`; returns (state, residual)."""
        state = self._observe(state, t, q, qd, tau)
        res = np.asarray(state.residual)
        self.log.sample(self._call, edge, t, q, qd, tau, res)
        hist.append((t, q, qd, tau, res))
        return state, res

    def _record(self, path, contact, n_done, failed, q_col, q_end, exec_s, moved, window):
        cols = [np.stack(col) for col in zip(*window)] if window else [np.zeros((0,))] * 5
        return observed_execution(
            self.grid, self.robot, path, contact=contact, n_done=n_done, failed_edge=failed,
            q_col=q_col, q_end=q_end, exec_s=exec_s, path_length=moved,
            signals=JointSignals.of_samples(*cols))

__all__ = ["FAULT_REASONS", "HardwareFault", "PathRefused", "RTDEBackend", "RTDEConfig",
           "TORQUE_SIGNALS", "check_path"]
