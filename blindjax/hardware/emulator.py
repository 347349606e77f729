"""A loopback UR e-Series controller emulator: RTDE (30004), dashboard (29999) and the script
port (30003), with a MuJoCo (C engine) UR10e behind them, for dry runs through `ur-rtde`.

    with EmulatorProcess(EmulatorConfig(host=free_loopback_host()), boxes=[...]) as emu:
        ...  # rtde_receive.RTDEReceiveInterface(host), rtde_control.RTDEControlInterface(host)
        emu.inject("protective_stop"); emu.report(remote_control=False); emu.snapshot()

    python -m blindjax.hardware.emulator scene=NAME_OR_PATH host=127.0.0.1

What is emulated: RTDE protocol v2 (version, controller version 5.15, output/input recipes over
the fields of `emulator_fields.OUTPUT_FIELDS`, start/pause, data at the requested frequency up
to 500 Hz); the dashboard queries ur-rtde and the backend's pre-flight make (remote control,
robot mode, safety status, program state, stop); the control script's register handshake
(`control_script`): ready/done in output_int_register_0, movej (trapezoidal joint profile),
servoj, stopj, servo_stop, speed_stop, protective_stop, get_tcp_offset, stop_script and
set_watchdog, which arms the controller's RTDE watchdog as the script does
(`rtde_set_watchdog("input_int_register_0", f, "stop")`: when no input package updates that
register for 1/f s, the program is stopped). A program stop (stop_script, the watchdog, the
dashboard's stop) stops the arm at `program_stop_decel` and removes the watchdog ("all
watchdogs are removed on program stop", the URScript manual).
The reported setup (robot mode, safety mode, Remote Control, speed scaling, payload, TCP:
`EmulatorConfig`, and `report(...)` at run time) can be set apart from the emulated arm so
that every pre-flight refusal can be tested.
Not emulated: every other script command (answered done, logged), script semantics beyond the
register handshake (the uploaded text is stored, not interpreted), the primary/secondary
interfaces' state streams, and the real controller's safety system (faults are injected).
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import select
import socket
import sys
import threading
import time

import numpy as np

from blindjax.errors import config_error
from blindjax.hardware import control_script as cs
from blindjax.hardware import protocol as rt
from blindjax.hardware.emulated_arm import EmulatedArm
from blindjax.hardware.emulator_fields import (
    OUTPUT_FIELDS,
    REPORTED,
    ControllerState,
    input_type,
    nan_like,
)
from blindjax.hardware.scene import load_scene
from blindjax.robot import params, ur10e
from blindjax.robot.tool import Tool

FAULTS = ("protective_stop", "emergency_stop", "drop_connection", "nan")
PORTS = ("rtde_port", "dashboard_port", "script_port")


@dataclasses.dataclass(frozen=True)
class EmulatorConfig:
    """host: loopback address to bind (ports are the controller's fixed ones, so tests pick a
    free 127.x.y.z). frequency: controller rate (Hz). kp, kd: joint PD gains (1/s², 1/s) of the
    computed-torque controller. torque_noise: (6,) white noise σ on the reported torques (Nm).
    version: (major, minor, bugfix, build) reported over RTDE and the dashboard. q_start: (6,).
    tool: what the arm carries, and the payload and TCP the controller reports. robot_mode,
    safety_mode: the reported codes at start (`protocol.ROBOT_MODES`, `SAFETY_MODES`);
    remote_control: the dashboard's "is in remote control"; speed_scaling: the reported
    trajectory scaling. program_stop_decel: rad/s² at which a program stop halts the arm (the
    real controller's rate is its own; 4 rad/s² is the backend's default stopJ)."""

    host: str = "127.0.0.1"
    rtde_port: int = 30004
    dashboard_port: int = 29999
    script_port: int = 30003
    frequency: float = 500.0
    kp: float = 400.0
    kd: float = 40.0
    torque_noise: tuple[float, ...] = params.TORQUE_NOISE_NM
    version: tuple[int, int, int, int] = (5, 15, 0, 0)
    q_start: tuple[float, ...] = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
    tool: Tool = Tool()
    robot_mode: int = rt.ROBOT_RUNNING
    safety_mode: int = rt.SAFETY_NORMAL
    remote_control: bool = True
    speed_scaling: float = 1.0
    program_stop_decel: float = 4.0

    def __post_init__(self):
        if not self.host.startswith("127."):
            raise config_error("host", self.host, "a loopback address 127.x.y.z")
        if not 0 < self.frequency <= 1000:
            raise config_error("frequency", self.frequency, "in (0, 1000] Hz")
        if not (self.kp > 0 and self.kd > 0 and self.program_stop_decel > 0):
            raise config_error("kp/kd/program_stop_decel", (self.kp, self.kd, self.program_stop_decel), "> 0")
        if len(self.q_start) != 6:
            raise config_error("q_start", self.q_start, "6 joint angles")
        if self.robot_mode not in rt.ROBOT_MODES or self.safety_mode not in rt.SAFETY_MODES:
            raise config_error("robot_mode/safety_mode", (self.robot_mode, self.safety_mode),
                               "codes of protocol.ROBOT_MODES / SAFETY_MODES")


class _RTDEClient:
    def __init__(self, sock):
        self.sock = sock
        self.outputs: dict[int, tuple[list[str], list[str]]] = {}
        self.inputs: dict[int, tuple[list[str], list[str]]] = {}
        self.started = False
        self.every = 1
        self.send_lock = threading.Lock()
        self.next_output = 1  # outputs and inputs number their recipes apart (as URControl)
        self.next_input = 1
        self.dropped = 0  # data packages not sent: the client was not reading (frozen)


class ControllerEmulator:
    """The emulated controller (see the module docstring). `commands`: every script command
    received, as dicts {t, id, name, args, int1}; `events`: what the controller did on its own
    ({t, kind: watchdog | program_stopped | at_rest, ...}); `dashboard_log`: every dashboard
    line; `script`: the last uploaded program text."""

    def __init__(self, config: EmulatorConfig = EmulatorConfig(), boxes=(), robot=None):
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
        self.clients: list[_RTDEClient] = []
        self._stop = threading.Event()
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
        for name, handler in zip(PORTS, (self._serve_rtde, self._serve_dashboard, self._serve_script)):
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
        self._stop.set()
        for s in self._servers + self._conns:
            _close(s)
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
        while not (self._stop.is_set() or self.offline):
            try:
                conn, _ = srv.accept()
            except (TimeoutError, OSError):
                continue
            if self.offline:
                _close(conn)
                break
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._conns.append(conn)
            self._spawn(self._guard, handler, conn)

    def _guard(self, handler, conn):
        try:
            handler(conn)
        except (ConnectionError, OSError, ValueError):
            pass
        finally:
            _close(conn)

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
                self._program_stop(fault, brake=False)
            elif fault == "nan":
                self.state.nan = True
        if fault == "drop_connection":
            self.offline = True
            for s in list(self._servers) + list(self._conns):
                _close(s)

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

    # --- simulation ------------------------------------------------------------------------
    def _sim_loop(self):
        dt = 1.0 / self.config.frequency
        next_t = time.monotonic()
        step = 0
        while not self._stop.is_set():
            with self.lock:
                self._watchdog_tick()
                self._script_tick()
                self.sim.step()
                self._publish()
                self._rest_tick()
            step += 1
            for cl in list(self.clients):
                if cl.started and step % cl.every == 0:
                    self._send_outputs(cl)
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

    def _program_stop(self, reason: str, brake: bool = True):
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
            self._program_stop("watchdog")

    # --- the control script's register handshake --------------------------------------------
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
            self._program_stop("stop_script")

    # --- RTDE ------------------------------------------------------------------------------
    def _serve_rtde(self, conn):
        cl = _RTDEClient(conn)
        self.clients.append(cl)
        try:
            while not self._stop.is_set():
                kind, payload = rt.recv_message(conn)
                self._rtde_message(cl, kind, payload)
        finally:
            self.clients.remove(cl)

    def _reply(self, cl, kind, payload=b""):
        with cl.send_lock:
            cl.sock.sendall(rt.message(kind, payload))

    def _rtde_message(self, cl, kind, payload):
        if kind == rt.REQUEST_PROTOCOL_VERSION:
            self._reply(cl, kind, bytes([1 if payload[:2] in (b"\x00\x01", b"\x00\x02") else 0]))
        elif kind == rt.GET_URCONTROL_VERSION:
            self._reply(cl, kind, np.array(self.config.version, ">u4").tobytes())
        elif kind == rt.SETUP_OUTPUTS:
            freq = float(np.frombuffer(payload[:8], ">f8")[0])
            names = [n for n in payload[8:].decode().split(",") if n]  # ur-rtde ends with ","
            types = [OUTPUT_FIELDS[n][0] if n in OUTPUT_FIELDS else "NOT_FOUND" for n in names]
            rid = cl.next_output
            cl.next_output += 1
            if "NOT_FOUND" not in types:
                cl.outputs[rid] = (names, types)
                cl.every = max(1, round(self.config.frequency / freq)) if freq > 0 else 1
            self._reply(cl, kind, bytes([rid if "NOT_FOUND" not in types else 0]) + ",".join(types).encode())
        elif kind == rt.SETUP_INPUTS:
            names = [n for n in payload.decode().split(",") if n]
            types = [input_type(n) or "NOT_FOUND" for n in names]
            rid = cl.next_input
            cl.next_input += 1
            ok = "NOT_FOUND" not in types
            if ok:
                cl.inputs[rid] = (names, types)
            self._reply(cl, kind, bytes([rid if ok else 0]) + ",".join(types).encode())
        elif kind == rt.START:
            cl.started = True
            self._reply(cl, kind, b"\x01")
        elif kind == rt.PAUSE:
            cl.started = False
            self._reply(cl, kind, b"\x01")
        elif kind == rt.DATA_PACKAGE:
            rid = payload[0]
            if rid in cl.inputs:
                names, types = cl.inputs[rid]
                if rt.struct_of(types).size != len(payload) - 1:
                    raise ValueError(f"input recipe {rid}: {len(payload) - 1} bytes for {names}")
                values = rt.unpack_values(types, payload[1:])
                with self.lock:
                    for n, v in zip(names, values):
                        if n.startswith("input_int_register_"):
                            i = int(n.rsplit("_", 1)[1])
                            self.state.in_int[i] = v
                            if i in (0, 24):  # the register the script's watchdog watches
                                self._last_update_t = self.sim.t
                        elif n.startswith("input_double_register_"):
                            self.state.in_double[int(n.rsplit("_", 1)[1])] = v

    def _send_outputs(self, cl):
        with self.lock:
            packets = []
            for rid, (names, types) in cl.outputs.items():
                values = [OUTPUT_FIELDS[n][1](self.state) for n in names]
                if self.state.nan:
                    values = [nan_like(t, v) for t, v in zip(types, values)]
                packets.append(bytes([rid]) + rt.pack_values(types, values))
        try:
            # a client that stopped reading (a frozen process) must not stall the controller:
            # drop its packages while its socket buffer is full, as ur-rtde would see a gap
            if not select.select([], [cl.sock], [], 0)[1]:
                cl.dropped += len(packets)
                return
            for p in packets:
                self._reply(cl, rt.DATA_PACKAGE, p)
        except (OSError, ValueError):
            cl.started = False

    # --- dashboard and script port ---------------------------------------------------------
    def _serve_dashboard(self, conn):
        conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
        buf = b""
        while not self._stop.is_set():
            chunk = conn.recv(4096)
            if not chunk:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                text = line.decode(errors="replace").strip()
                self.dashboard_log.append(text)
                conn.sendall((self._dashboard_answer(text) + "\n").encode())

    def _dashboard_answer(self, text: str) -> str:
        v = ".".join(map(str, self.config.version))
        low = text.lower()
        s = self.state
        with self.lock:
            running = s.runtime_state == rt.RUNTIME_PLAYING
            safety = rt.SAFETY_MODES.get(s.safety_mode, "UNDEFINED_SAFETY_MODE")
            answers = {
                "polyscopeversion": f"URSoftware {v} (Dec 15 2026)", "version": v,
                "is in remote control": "true" if s.remote_control else "false",
                "robotmode": "Robotmode: " + rt.ROBOT_MODES.get(s.robot_mode, "NO_CONTROLLER"),
                "safetystatus": "Safetystatus: " + safety, "safetymode": "Safetymode: " + safety,
                "programstate": ("PLAYING" if running else "STOPPED") + " <unnamed>",
                "running": f"Program running: {'true' if running else 'false'}",
                "stop": "Stopped", "power on": "Powering on", "brake release": "Brake releasing",
                "close safety popup": "closing safety popup",
                "unlock protective stop": "Protective stop releasing",
                "get serial number": "20265000000", "get robot model": "UR10",
            }
            if low == "stop":
                self._program_stop("dashboard")
        return answers.get(low, f"could not understand: '{text}'")

    def _serve_script(self, conn):
        conn.settimeout(0.05)
        data = b""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(65536)
            except TimeoutError:
                if data:  # the program arrived whole: run it
                    self._run_program(data.decode(errors="replace"))
                    data = b""
                continue
            if not chunk:
                break
            data += chunk
        if data:
            self._run_program(data.decode(errors="replace"))

    def _run_program(self, text: str):
        with self.lock:
            self.script = text
            s = self.state
            if s.safety_mode != rt.SAFETY_NORMAL or s.robot_mode != rt.ROBOT_RUNNING:
                return  # a stopped or unpowered arm does not start programs
            s.runtime_state = rt.RUNTIME_PLAYING
            self._cmd_active = 0
            s.out_int[0] = cs.READY


def _close(sock):
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()


def free_loopback_host(ports=(30004, 29999, 30003), tries: int = 64) -> str:
    """A 127.x.y.z address whose controller ports are all free (ur-rtde's ports are fixed)."""
    rng = np.random.default_rng()
    for _ in range(tries):
        host = f"127.{rng.integers(1, 255)}.{rng.integers(0, 255)}.{rng.integers(1, 255)}"
        try:
            for p in ports:
                with socket.socket() as s:
                    s.bind((host, p))
            return host
        except OSError:
            continue
    raise RuntimeError(f"no free loopback address for ports {ports} after {tries} tries")


def main(argv=None):
    """`python -m blindjax.hardware.emulator [scene=NAME_OR_PATH] [host=127.0.0.1]` (key=value,
    as the runner's overrides; --scene/--host also work). Serves until Ctrl-C."""
    argv = sys.argv[1:] if argv is None else argv
    args = [f"--{a}" if "=" in a and not a.startswith("-") else a for a in argv]
    ap = argparse.ArgumentParser(description="loopback UR controller emulator")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--scene", default=None, help="scene YAML (blindjax.hardware.scene)")
    ns = ap.parse_args(args)
    try:
        scene = load_scene(ns.scene) if ns.scene else None
        cfg = EmulatorConfig(host=ns.host, **({"q_start": scene.q_start, "tool": scene.tool} if scene else {}))
        emu = ControllerEmulator(cfg, boxes=scene.emulator_boxes() if scene else ()).start()
    except (OSError, ValueError) as err:  # a port in use, a bad scene or host: one line
        sys.exit(f"emulator: {err}")
    print(f"controller emulator on {ns.host}: RTDE 30004, dashboard 29999, script 30003"
          f"{'; scene ' + ns.scene if scene else ''}; Ctrl-C stops", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        emu.stop()


def _serve_process(config, boxes, conn):
    try:
        emu = ControllerEmulator(config, boxes=boxes).start()
    except Exception as err:  # reported to the parent, which raises it
        conn.send(("error", f"{type(err).__name__}: {err}"))
        conn.close()
        return
    conn.send(("ready", None))
    try:
        while True:
            if not conn.poll(0.5):
                continue
            op, arg = conn.recv()
            if op == "stop":
                break
            if op == "inject":
                emu.inject(arg)
                conn.send(None)
            elif op == "report":
                try:
                    emu.report(**arg)
                    conn.send(None)
                except ValueError as err:
                    conn.send(err)
            elif op == "get":
                with emu.lock:
                    conn.send({"commands": list(emu.commands), "events": list(emu.events),
                               "dashboard": list(emu.dashboard_log), "script": emu.script,
                               "in_contact": emu.sim.in_contact(), "q": emu.state.q.tolist(),
                               "qd": emu.state.qd.tolist(), "t": emu.state.t,
                               "runtime_state": emu.state.runtime_state,
                               "watchdog_s": emu._watchdog_s,
                               "dropped": sum(c.dropped for c in emu.clients)})
    except (EOFError, OSError):
        pass
    finally:
        emu.stop()
        conn.close()


class EmulatorProcess:
    """The emulator in a child process. ur-rtde's Python bindings hold the GIL while they block
    (its constructors wait for the controller's answers), so an emulator sharing the client's
    interpreter would deadlock (measured: the constructor never returned). Use as a context
    manager; `inject(fault)`, `report(**values)`, `snapshot()` -> {commands, events, dashboard,
    script, in_contact, q, qd, t, runtime_state, watchdog_s, dropped}. A failed start (a port
    in use) raises its error here."""

    def __init__(self, config: EmulatorConfig = EmulatorConfig(), boxes=(), start_timeout_s: float = 60.0):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.config = config
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve_process, args=(config, list(boxes), child), daemon=True)
        self._timeout = start_timeout_s

    def start(self) -> EmulatorProcess:
        self._proc.start()
        if not self._conn.poll(self._timeout):
            self.stop()
            raise TimeoutError(f"the controller emulator did not start within {self._timeout} s")
        try:
            status, message = self._conn.recv()
        except EOFError:
            self._proc.join(timeout=5.0)
            raise RuntimeError(f"the controller emulator's process ended before it started "
                               f"(exit code {self._proc.exitcode}; a script that starts it needs "
                               f"an `if __name__ == '__main__':` guard)") from None
        if status == "error":
            self._proc.join(timeout=5.0)
            raise RuntimeError(f"the controller emulator on {self.config.host} did not start: {message}")
        return self

    def _ask(self, op, arg=None, timeout=10.0):
        self._conn.send((op, arg))
        if not self._conn.poll(timeout):
            raise TimeoutError(f"the controller emulator did not answer {op!r} within {timeout} s")
        answer = self._conn.recv()
        if isinstance(answer, Exception):
            raise answer
        return answer

    def inject(self, fault: str):
        if fault not in FAULTS:
            raise ValueError(f"fault {fault!r} is not one of {FAULTS}")
        self._ask("inject", fault)

    def report(self, **values):
        self._ask("report", values)

    def snapshot(self) -> dict:
        return self._ask("get")

    def stop(self):
        if self._proc.is_alive():
            try:
                self._conn.send(("stop", None))
            except OSError:
                pass
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(timeout=2.0)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


if __name__ == "__main__":
    main()
