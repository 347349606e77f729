"""The emulated controller: the arm stepped at the controller's rate, the program's state, the
control script's register handshake, the RTDE watchdog, injected faults and the reported
setup, and the threads that serve its three ports (`rtde_server`, `dashboard`, `script_port`)."""

from __future__ import annotations

import errno
import socket
import threading
import time

import numpy as np

from blindjax.hardware import control_script as cs
from blindjax.hardware import protocol as rt
from blindjax.hardware.emulator.arm import EmulatedArm
from blindjax.hardware.emulator.config import DEFAULT_CONFIG, FAULTS, PORTS, EmulatorConfig
from blindjax.hardware.emulator.dashboard import serve_dashboard
from blindjax.hardware.emulator.fields import REPORTED, ControllerState
from blindjax.hardware.emulator.loopback import close, free_loopback_host
from blindjax.hardware.emulator.rtde_server import RTDEClient, send_outputs, serve_rtde
from blindjax.hardware.emulator.script_port import serve_script
from blindjax.robot import ur10e


class ControllerEmulator:
    """The emulated controller (see the package docstring). `commands`: every script command
    received, as dicts {t, id, name, args, int1}; `events`: what the controller did on its own
    ({t, kind: watchdog | program_stopped | at_rest, ...}); `dashboard_log`: every dashboard
    line; `script`: the last uploaded program text."""

    def __init__(self, config: EmulatorConfig = DEFAULT_CONFIG, boxes=(), robot=None):
        self.config = c = config
        self.sim = EmulatedArm(robot or ur10e(), list(boxes), c.frequency, c.kp, c.kd, c.torque_noise,
                               c.q_start, c.tool)
        self.state = ControllerState(c.tool, c.robot_mode, c.safety_mode, c.remote_control,
                                     c.speed_scaling)
        self.lock = threading.RLock()
        self.commands: list[dict] = []
        self.events: list[dict] = []
        self.dashboard_log: list[str] = []
        self.script = ""
        self.clients: list[RTDEClient] = []
        self.stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._servers: list[socket.socket] = []
        self._conns: list[socket.socket] = []
        self.offline = False  # after drop_connection: nothing is served again
        self._cmd_active = 0
        self._blocking = False
        self._watchdog_s: float | None = None  # armed watchdog's period (s of controller time)
        self._last_update_t = 0.0  # the watchdog's register, last updated (controller time)
        self._awaiting_rest: str | None = None  # a stop whose arrival at rest is reported
        self._ids = cs.command_ids()
        self._names = {v: k for k, v in self._ids.items()}
        self._publish()

    # --- lifecycle -------------------------------------------------------------------------
    def start(self) -> ControllerEmulator:
        c = self.config
        for name, handler in zip(PORTS, (serve_rtde, serve_dashboard, serve_script)):
            port = getattr(c, name)
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                srv.bind((c.host, port))
            except OSError as err:
                srv.close()
                self.stop()
                if err.errno != errno.EADDRINUSE:
                    raise
                raise OSError(err.errno, f"port {port} on {c.host} is in use (another emulator or "
                              f"controller listens there): start the emulator on another loopback "
                              f"address, e.g. host={free_loopback_host()}") from None
            srv.listen(8)
            srv.settimeout(0.2)
            self._servers.append(srv)
            self._spawn(self._accept_loop, srv, handler)
        self._spawn(self._sim_loop)
        return self

    def stop(self):
        self.stopping.set()
        for s in self._servers + self._conns:
            close(s)
        for th in self._threads:
            th.join(timeout=2.0)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _spawn(self, fn, *args):
        th = threading.Thread(target=fn, args=args, daemon=True)
        th.start()
        self._threads.append(th)

    def _accept_loop(self, srv, handler):
        while not (self.stopping.is_set() or self.offline):
            try:
                conn, _ = srv.accept()
            except (TimeoutError, OSError):
                continue
            if self.offline:
                close(conn)
                break
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._conns.append(conn)
            self._spawn(self._guard, handler, conn)

    def _guard(self, handler, conn):
        try:
            handler(self, conn)
        except (ConnectionError, OSError, ValueError):
            pass
        finally:
            close(conn)

    # --- faults and the reported setup -------------------------------------------------------
    def inject(self, fault: str):
        """One of FAULTS: protective_stop / emergency_stop brake the arm and stop the program;
        drop_connection is a pulled cable: every socket and listener closes and no client can
        connect again for the rest of the run (the program goes on until its watchdog, if armed,
        stops it); nan sends NaN in every double field.

        Why no reconnection: ur-rtde 1.6.5's control interface reconnects on its own from a
        background thread, and when that succeeded here its reconnect loop corrupted the
        client's heap (glibc "malloc(): mismatching next->prev_size", a gdb backtrace in issue
        19's note) within seconds. A cable pull refuses reconnection, so the fault is modelled
        as one."""
        if fault not in FAULTS:
            raise ValueError(f"fault {fault!r} is not one of {FAULTS}")
        with self.lock:
            if fault in ("protective_stop", "emergency_stop"):
                self.sim.brake = True
                self.state.set_safety_mode(3 if fault == "protective_stop" else 7)
                self.program_stop(fault, brake=False)
            elif fault == "nan":
                self.state.nan = True
        if fault == "drop_connection":
            self.offline = True
            for s in list(self._servers) + list(self._conns):
                close(s)

    def report(self, **values):
        """Report values of `REPORTED` apart from the emulated arm (what a misconfigured or
        stopped controller would say): robot_mode, safety_mode, remote_control, speed_scaling,
        speed_fraction, payload_kg, payload_cog, tcp."""
        unknown = sorted(set(values) - set(REPORTED))
        if unknown:
            raise ValueError(f"cannot report {unknown}: one of {REPORTED}")
        with self.lock:
            for name, value in values.items():
                if name == "safety_mode":
                    self.state.set_safety_mode(value)
                else:
                    setattr(self.state, name, np.asarray(value, np.float64) if name in ("payload_cog", "tcp")
                            else value)

    def in_contact(self) -> bool:
        with self.lock:
            return self.sim.in_contact()

    def snapshot(self) -> dict:
        """{commands, events, dashboard, script, in_contact, q, qd, t, runtime_state, watchdog_s,
        dropped}, read at one instant (what `EmulatorProcess.snapshot` returns)."""
        with self.lock:
            return {"commands": list(self.commands), "events": list(self.events),
                    "dashboard": list(self.dashboard_log), "script": self.script,
                    "in_contact": self.sim.in_contact(), "q": self.state.q.tolist(),
                    "qd": self.state.qd.tolist(), "t": self.state.t,
                    "runtime_state": self.state.runtime_state,
                    "watchdog_s": self._watchdog_s,
                    "dropped": sum(c.dropped for c in self.clients)}

    # --- simulation ------------------------------------------------------------------------
    def _sim_loop(self):
        dt = 1.0 / self.config.frequency
        next_t = time.monotonic()
        step = 0
        while not self.stopping.is_set():
            with self.lock:
                self._watchdog_tick()
                self._script_tick()
                self.sim.step()
                self._publish()
                self._rest_tick()
            step += 1
            for cl in list(self.clients):
                if cl.started and step % cl.every == 0:
                    send_outputs(self, cl)
            next_t += dt
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:  # fell behind (contended CPU): don't try to catch up in a burst
                next_t = time.monotonic()

    def _publish(self):
        s, sim = self.state, self.sim
        s.t, s.q, s.qd = sim.t, sim.data.qpos.copy(), sim.data.qvel.copy()
        s.q_ref, s.qd_ref, s.qdd_ref, s.tau_meas = sim.q_ref.copy(), sim.qd_ref.copy(), sim.qdd_ref.copy(), sim.tau_meas.copy()
        s.tcp_pose = sim.tcp_pose(s.tcp)

    def _event(self, kind: str, **detail):
        self.events.append({"t": self.sim.t, "kind": kind, **detail})

    def _rest_tick(self):
        if self._awaiting_rest is not None and not self.sim.moving() and self.sim.speed() < 1e-2:
            self._event("at_rest", after=self._awaiting_rest)
            self._awaiting_rest = None

    def program_stop(self, reason: str, brake: bool = True):
        """The program stops (stop_script, the watchdog, the dashboard, a safety stop): the arm
        halts, the script's registers rest, every watchdog is removed."""
        s = self.state
        was_running = s.runtime_state == rt.RUNTIME_PLAYING
        s.runtime_state = rt.RUNTIME_STOPPED
        self._cmd_active, self._watchdog_s = 0, None
        if brake and self.sim.moving():
            self.sim.stop(self.config.program_stop_decel)
        if was_running or reason != "stop_script":
            self._event("program_stopped", reason=reason, speed=self.sim.speed())
            self._awaiting_rest = reason

    def _watchdog_tick(self):
        if (self._watchdog_s is not None and self.state.runtime_state == rt.RUNTIME_PLAYING
                and self.sim.t - self._last_update_t > self._watchdog_s):
            self._event("watchdog", period=self._watchdog_s, last_update=self._last_update_t)
            self.program_stop("watchdog")

    # --- the program and the control script's register handshake ---------------------------
    def run_program(self, text: str):
        """A program uploaded to the script port starts (its text is stored, not interpreted)."""
        with self.lock:
            self.script = text
            s = self.state
            if s.safety_mode != rt.SAFETY_NORMAL or s.robot_mode != rt.ROBOT_RUNNING:
                return  # a stopped or unpowered arm does not start programs
            s.runtime_state = rt.RUNTIME_PLAYING
            self._cmd_active = 0
            s.out_int[0] = cs.READY

    def write_inputs(self, names, values):
        """An RTDE input package: the registers it names take its values."""
        with self.lock:
            for n, v in zip(names, values):
                if n.startswith("input_int_register_"):
                    i = int(n.rsplit("_", 1)[1])
                    self.state.in_int[i] = v
                    if i in (0, 24):  # the register the script's watchdog watches
                        self._last_update_t = self.sim.t
                elif n.startswith("input_double_register_"):
                    self.state.in_double[int(n.rsplit("_", 1)[1])] = v

    def _script_tick(self):
        s = self.state
        if s.runtime_state != rt.RUNTIME_PLAYING:
            return
        cmd = int(s.in_int[0])
        if self._cmd_active == 0:
            if cmd == 0:
                s.out_int[0] = cs.READY
                return
            self._cmd_active = cmd
            self._begin(cmd)
            return
        # a command is in progress or done: wait for the motion, then for the clear (cmd 0)
        if s.out_int[0] != cs.DONE and not (self._blocking and self.sim.moving()):
            s.out_int[0] = cs.DONE
        if cmd == 0 and s.out_int[0] == cs.DONE:
            self._cmd_active = 0
            s.out_int[0] = cs.READY

    def _begin(self, cmd: int):
        s, sim, ids = self.state, self.sim, self._ids
        args = s.in_double[:12].copy()
        name = self._names.get(cmd, f"unknown_{cmd}")
        self.commands.append({"t": sim.t, "id": cmd, "name": name, "args": args.tolist(),
                              "int1": int(s.in_int[1])})
        self._blocking = False
        s.out_int[0] = 0  # busy
        if cmd == ids["movej"]:
            sim.move_to(args[:6], args[6], args[7])
            self._blocking = int(s.in_int[1]) == 0
        elif cmd == ids["servoj"]:
            sim.servo_to(args[:6], args[8])
        elif cmd in (ids["stopj"], ids["servo_stop"], ids["speed_stop"]):
            sim.stop(args[0] if cmd == ids["stopj"] and args[0] > 0 else 4.0)
            self._awaiting_rest = name
        elif cmd == ids["protective_stop"]:
            self.inject("protective_stop")
        elif cmd == ids["get_tcp_offset"]:
            s.out_double[:6] = s.tcp
        elif cmd == ids["set_watchdog"]:
            if args[0] > 0:
                self._watchdog_s, self._last_update_t = 1.0 / args[0], sim.t
        elif cmd == ids["stop_script"]:
            self.program_stop("stop_script")
