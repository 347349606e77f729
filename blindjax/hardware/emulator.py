"""A loopback UR e-Series controller emulator: RTDE (30004), dashboard (29999) and the script
port (30003), with a MuJoCo (C engine) UR10e behind them, for dry runs through `ur-rtde`.

    emu = ControllerEmulator(EmulatorConfig(host="127.0.0.1"), boxes=[...]); emu.start()
    ...  # rtde_receive.RTDEReceiveInterface("127.0.0.1"), rtde_control.RTDEControlInterface(...)
    emu.inject("protective_stop"); emu.commands  # every motion command received
    emu.stop()

    python -m blindjax.hardware.emulator --host 127.0.0.1 --scene scene.yaml

What is emulated: RTDE protocol v2 (version, controller version 5.15, output/input recipes over
the fields in `OUTPUT_FIELDS`/input registers, start/pause, data at the requested frequency up
to 500 Hz); the dashboard commands ur-rtde sends at connect; the control script's register
handshake (`control_script`): ready/done in output_int_register_0, moveJ (trapezoidal joint
profile), servoJ (target reached over `time`), stopJ, servoStop, stopScript, protectiveStop.
Not emulated: every other script command (answered done, logged), script semantics beyond the
register handshake (the uploaded text is stored, not interpreted), the primary/secondary
interfaces' state streams, and the real controller's safety system (faults are injected).

The arm: `arm_mjmodel` (the same UR10e MJCF as the MJX backend) with boxes as obstacles, a
computed-torque joint controller (nominal model + modelled friction, which the simulated arm
also feels), stepped in real time at 500 Hz. actual_current = τ / K (K from FACTS.md),
actual_current_as_torque = τ, target_moment = τ.
"""

from __future__ import annotations

import argparse
import dataclasses
import socket
import sys
import threading
import time

import mujoco
import numpy as np

from blindjax.errors import config_error
from blindjax.hardware import control_script as cs
from blindjax.hardware import protocol as rt
from blindjax.hardware.scene import load_scene
from blindjax.robot import params, ur10e
from blindjax.robot.dynamics import COULOMB, COULOMB_VELOCITY, VISCOUS, arm_mjmodel

TORQUE_CONSTANT = np.array([10.0, 10.70, 8.46, 9.00, 9.48, 10.12])  # Nm/A, FACTS.md
N_REGISTERS = 48
# RTDE safety_status_bits: bit 0 normal, 2 protective stop, 6 robot e-stop, 7 e-stop.
SAFETY_NORMAL, SAFETY_PROTECTIVE, SAFETY_ESTOP = 1 << 0, 1 << 2, (1 << 6) | (1 << 7)
SAFETY_MODE = {"normal": 1, "protective_stop": 3, "emergency_stop": 7}
RUNTIME_STOPPED, RUNTIME_PLAYING = 1, 2
FAULTS = ("protective_stop", "emergency_stop", "drop_connection", "nan")


@dataclasses.dataclass(frozen=True)
class EmulatorConfig:
    """host: loopback address to bind (ports are the controller's fixed ones, so tests pick a
    free 127.x.y.z). frequency: controller rate (Hz). kp, kd: joint PD gains (1/s², 1/s) of the
    computed-torque controller. torque_noise: (6,) white noise σ on the reported torques (Nm).
    version: (major, minor, bugfix, build) reported over RTDE and the dashboard."""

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

    def __post_init__(self):
        if not self.host.startswith("127."):
            raise config_error("host", self.host, "a loopback address 127.x.y.z")
        if not 0 < self.frequency <= 1000:
            raise config_error("frequency", self.frequency, "in (0, 1000] Hz")
        if not (self.kp > 0 and self.kd > 0):
            raise config_error("kp/kd", (self.kp, self.kd), "> 0")
        if len(self.q_start) != 6:
            raise config_error("q_start", self.q_start, "6 joint angles")


def _field_table():
    """RTDE output field -> (type name, getter(state))."""
    d6 = "VECTOR6D"
    t = {
        "timestamp": ("DOUBLE", lambda s: s.t),
        "actual_q": (d6, lambda s: s.q), "actual_qd": (d6, lambda s: s.qd),
        "target_q": (d6, lambda s: s.q_ref), "target_qd": (d6, lambda s: s.qd_ref),
        "target_qdd": (d6, lambda s: s.qdd_ref),
        "actual_current": (d6, lambda s: s.tau_meas / TORQUE_CONSTANT),
        "target_current": (d6, lambda s: s.tau_meas / TORQUE_CONSTANT),
        "actual_current_as_torque": (d6, lambda s: s.tau_meas),
        "target_moment": (d6, lambda s: s.tau_meas),
        "joint_control_output": (d6, lambda s: s.tau_meas / TORQUE_CONSTANT),
        "actual_TCP_pose": (d6, lambda s: s.tcp), "target_TCP_pose": (d6, lambda s: s.tcp),
        "actual_TCP_speed": (d6, lambda s: np.zeros(6)), "target_TCP_speed": (d6, lambda s: np.zeros(6)),
        "actual_TCP_force": (d6, lambda s: np.zeros(6)), "ft_raw_wrench": (d6, lambda s: np.zeros(6)),
        "joint_temperatures": (d6, lambda s: np.full(6, 30.0)),
        "actual_joint_voltage": (d6, lambda s: np.full(6, 48.0)),
        "actual_execution_time": ("DOUBLE", lambda s: 0.0001),
        "robot_mode": ("INT32", lambda s: 7), "joint_mode": ("VECTOR6INT32", lambda s: [253] * 6),
        "safety_mode": ("INT32", lambda s: s.safety_mode),
        "safety_status": ("INT32", lambda s: s.safety_mode),
        "runtime_state": ("UINT32", lambda s: s.runtime_state),
        "robot_status_bits": ("UINT32", lambda s: 1 | (2 if s.runtime_state == RUNTIME_PLAYING else 0)),
        "safety_status_bits": ("UINT32", lambda s: s.safety_bits),
        "speed_scaling": ("DOUBLE", lambda s: 1.0), "target_speed_fraction": ("DOUBLE", lambda s: 1.0),
        "actual_momentum": ("DOUBLE", lambda s: 0.0), "actual_main_voltage": ("DOUBLE", lambda s: 48.0),
        "actual_robot_voltage": ("DOUBLE", lambda s: 48.0), "actual_robot_current": ("DOUBLE", lambda s: 1.0),
        "actual_tool_accelerometer": ("VECTOR3D", lambda s: [0.0, 0.0, 9.81]),
        "actual_digital_input_bits": ("UINT64", lambda s: 0),
        "actual_digital_output_bits": ("UINT64", lambda s: 0),
        "standard_analog_input0": ("DOUBLE", lambda s: 0.0), "standard_analog_input1": ("DOUBLE", lambda s: 0.0),
        "standard_analog_output0": ("DOUBLE", lambda s: 0.0), "standard_analog_output1": ("DOUBLE", lambda s: 0.0),
        "output_bit_registers0_to_31": ("UINT32", lambda s: 0),
        "output_bit_registers32_to_63": ("UINT32", lambda s: 0),
        "tool_mode": ("UINT32", lambda s: 0), "tool_analog_input0": ("DOUBLE", lambda s: 0.0),
        "tool_analog_input1": ("DOUBLE", lambda s: 0.0),
        "tool_output_voltage": ("INT32", lambda s: 0), "tool_output_current": ("DOUBLE", lambda s: 0.0),
        "tool_temperature": ("DOUBLE", lambda s: 30.0), "payload": ("DOUBLE", lambda s: 0.0),
    }
    for i in range(N_REGISTERS):
        t[f"output_int_register_{i}"] = ("INT32", lambda s, i=i: int(s.out_int[i]))
        t[f"output_double_register_{i}"] = ("DOUBLE", lambda s, i=i: float(s.out_double[i]))
    return t


OUTPUT_FIELDS = _field_table()


def _input_type(name: str) -> str | None:
    for prefix, kind in (("input_int_register_", "INT32"), ("input_double_register_", "DOUBLE"),
                         ("input_bit_register_", "BOOL")):
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return kind
    if name in ("speed_slider_mask", "standard_digital_output_mask", "standard_digital_output",
                "configurable_digital_output_mask", "configurable_digital_output",
                "tool_digital_output_mask", "tool_digital_output"):
        return "UINT32" if "speed" in name else "UINT8"
    if name in ("speed_slider_fraction", "external_force_torque"):
        return "DOUBLE" if name == "speed_slider_fraction" else "VECTOR6D"
    return None


class _ArmSim:
    """The MuJoCo arm and its trajectory generator (one thread steps it)."""

    def __init__(self, config: EmulatorConfig, boxes, robot):
        world = "\n".join(
            f'    <geom class="world" type="box" pos="{" ".join(map(str, b["center"]))}" '
            f'size="{" ".join(map(str, b["half_extents"]))}"/>' for b in boxes)
        self.model = arm_mjmodel(robot, 1.0 / config.frequency, world)
        self.data = mujoco.MjData(self.model)
        self.cfg = config
        self.rng = np.random.default_rng(0)
        self.data.qpos[:] = config.q_start
        mujoco.mj_forward(self.model, self.data)
        self.q_ref = np.array(config.q_start, float)
        self.qd_ref = np.zeros(6)
        self.qdd_ref = np.zeros(6)
        self.traj = None  # (t0, q0, dq unit, length, v, a) trapezoid, or servo/stop tuples
        self.tau_meas = np.zeros(6)
        self.t = 0.0
        self.brake = False

    def friction(self, qd):
        return np.asarray(VISCOUS) * qd + np.asarray(COULOMB) * np.tanh(qd / COULOMB_VELOCITY)

    def move_to(self, q, speed, accel):
        q0 = self.q_ref.copy()
        delta = np.asarray(q, float) - q0
        length = float(np.max(np.abs(delta)))  # the leading joint moves at speed (UR's movej)
        self.traj = ("move", self.t, q0, delta / max(length, 1e-12), length, speed, accel)

    def servo_to(self, q, duration):
        self.traj = ("servo", self.t, self.q_ref.copy(), np.asarray(q, float), max(duration, 1e-3))

    def stop(self, decel):
        self.traj = ("stop", decel)

    def moving(self) -> bool:
        return self.traj is not None

    def _reference(self, dt):
        kind = None if self.traj is None else self.traj[0]
        if kind == "move":
            _, t0, q0, u, length, v, a = self.traj
            s, sd, sdd = _trapezoid(self.t - t0, length, v, a)
            self.q_ref, self.qd_ref, self.qdd_ref = q0 + u * s, u * sd, u * sdd
            if s >= length and sd == 0.0:
                self.traj = None
        elif kind == "servo":
            _, t0, q0, q1, dur = self.traj
            f = min((self.t - t0) / dur, 1.0)
            self.q_ref, self.qd_ref, self.qdd_ref = q0 + f * (q1 - q0), (q1 - q0) / dur * (f < 1), np.zeros(6)
            if f >= 1.0:
                self.traj, self.qd_ref = None, np.zeros(6)
        elif kind == "stop":
            speed = np.linalg.norm(self.qd_ref)
            if speed <= self.traj[1] * dt:
                self.qd_ref, self.qdd_ref, self.traj = np.zeros(6), np.zeros(6), None
            else:
                self.qdd_ref = -self.qd_ref / speed * self.traj[1]
                self.qd_ref = self.qd_ref + self.qdd_ref * dt
                self.q_ref = self.q_ref + self.qd_ref * dt
        else:
            self.qd_ref, self.qdd_ref = np.zeros(6), np.zeros(6)

    def step(self):
        m, d, dt = self.model, self.data, self.model.opt.timestep
        if self.brake:  # protective / emergency stop: hold where it is (a category-1 stop)
            self.q_ref, self.traj = d.qpos.copy(), None
        self._reference(dt)
        mass = np.zeros((6, 6))
        mujoco.mj_fullM(m, d, mass)
        qdd = self.qdd_ref + self.cfg.kp * (self.q_ref - d.qpos) + self.cfg.kd * (self.qd_ref - d.qvel)
        tau = mass @ qdd + d.qfrc_bias + self.friction(d.qvel)
        d.qfrc_applied[:] = tau - self.friction(d.qvel)  # the arm's own friction eats some
        mujoco.mj_step(m, d)
        self.tau_meas = tau + self.rng.normal(0.0, self.cfg.torque_noise)
        self.t += dt

    def in_contact(self) -> bool:
        return self.data.ncon > 0


def _trapezoid(t, length, v, a):
    """Position, velocity, acceleration at time t along a rest-to-rest trapezoid."""
    if length <= 0:
        return 0.0, 0.0, 0.0
    t_acc = v / a
    if a * t_acc**2 > length:  # triangular
        t_acc = np.sqrt(length / a)
        v = a * t_acc
    t_flat = (length - a * t_acc**2) / v
    total = 2 * t_acc + t_flat
    if t <= 0:
        return 0.0, 0.0, 0.0
    if t < t_acc:
        return 0.5 * a * t * t, a * t, a
    if t < t_acc + t_flat:
        return 0.5 * a * t_acc**2 + v * (t - t_acc), v, 0.0
    if t < total:
        r = total - t
        return length - 0.5 * a * r * r, a * r, -a
    return length, 0.0, 0.0


class _State:
    """What the RTDE outputs read (written by the sim thread under the emulator's lock)."""

    def __init__(self):
        self.t = 0.0
        self.q = self.qd = self.q_ref = self.qd_ref = self.qdd_ref = self.tau_meas = np.zeros(6)
        self.tcp = np.zeros(6)
        self.safety_mode, self.safety_bits = SAFETY_MODE["normal"], SAFETY_NORMAL
        self.runtime_state = RUNTIME_STOPPED
        self.out_int = np.zeros(N_REGISTERS, np.int64)
        self.out_double = np.zeros(N_REGISTERS)
        self.in_int = np.zeros(N_REGISTERS, np.int64)
        self.in_double = np.zeros(N_REGISTERS)
        self.nan = False


class _RTDEClient:
    def __init__(self, sock):
        self.sock = sock
        self.outputs: dict[int, tuple[list[str], list[str], float]] = {}
        self.inputs: dict[int, tuple[list[str], list[str]]] = {}
        self.started = False
        self.every = 1
        self.send_lock = threading.Lock()
        self.next_output = 1  # outputs and inputs number their recipes apart (as URControl)
        self.next_input = 1


class ControllerEmulator:
    """The emulated controller (see the module docstring). `commands`: every motion command
    the control script received, as dicts {t, id, name, args}; `dashboard_log`: every
    dashboard line; `script`: the last uploaded program text."""

    def __init__(self, config: EmulatorConfig = EmulatorConfig(), boxes=(), robot=None):
        self.config = config
        self.sim = _ArmSim(config, list(boxes), robot or ur10e())
        self.state = _State()
        self.lock = threading.RLock()
        self.commands: list[dict] = []
        self.dashboard_log: list[str] = []
        self.script = ""
        self.clients: list[_RTDEClient] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._servers: list[socket.socket] = []
        self._conns: list[socket.socket] = []
        self.offline = False  # after drop_connection: nothing is served again
        self._cmd_active = 0
        self._ids = cs.command_ids()
        self._names = {v: k for k, v in self._ids.items()}
        self._publish()

    # --- lifecycle -------------------------------------------------------------------------
    def start(self) -> ControllerEmulator:
        c = self.config
        for port, handler in ((c.rtde_port, self._serve_rtde), (c.dashboard_port, self._serve_dashboard),
                              (c.script_port, self._serve_script)):
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((c.host, port))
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

    # --- faults ----------------------------------------------------------------------------
    def inject(self, fault: str):
        """One of FAULTS: protective_stop / emergency_stop brake the arm and stop the program;
        drop_connection is a pulled cable: every socket and listener closes and no client can
        connect again for the rest of the run (the arm goes on with the command it had, as a
        real controller's does); nan sends NaN in every double field.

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
                self.state.safety_mode = SAFETY_MODE[fault]
                self.state.safety_bits = SAFETY_PROTECTIVE if fault == "protective_stop" else SAFETY_ESTOP
                self.state.runtime_state = RUNTIME_STOPPED
            elif fault == "nan":
                self.state.nan = True
        if fault == "drop_connection":
            self.offline = True
            for s in list(self._servers) + list(self._conns):
                _close(s)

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
                self._script_tick()
                self.sim.step()
                self._publish()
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
        flange = sim.data.site_xpos[-1] if sim.model.nsite else np.zeros(3)
        s.tcp = np.concatenate([flange, np.zeros(3)])

    # --- the control script's register handshake --------------------------------------------
    def _script_tick(self):
        s = self.state
        if s.runtime_state != RUNTIME_PLAYING:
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
        elif cmd == ids["protective_stop"]:
            self.inject("protective_stop")
        elif cmd == ids["stop_script"]:
            s.runtime_state = RUNTIME_STOPPED
            self._cmd_active = 0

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
            types = [_input_type(n) or "NOT_FOUND" for n in names]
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
                            self.state.in_int[int(n.rsplit("_", 1)[1])] = v
                        elif n.startswith("input_double_register_"):
                            self.state.in_double[int(n.rsplit("_", 1)[1])] = v

    def _send_outputs(self, cl):
        with self.lock:
            packets = []
            for rid, (names, types) in cl.outputs.items():
                values = [OUTPUT_FIELDS[n][1](self.state) for n in names]
                if self.state.nan:
                    values = [_nan_like(t, v) for t, v in zip(types, values)]
                packets.append(bytes([rid]) + rt.pack_values(types, values))
        try:
            for p in packets:
                self._reply(cl, rt.DATA_PACKAGE, p)
        except OSError:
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
        answers = {
            "polyscopeversion": f"URSoftware {v} (Dec 15 2026)", "version": v,
            "is in remote control": "true", "robotmode": "Robotmode: RUNNING",
            "safetystatus": "Safetystatus: " + {1: "NORMAL", 3: "PROTECTIVE_STOP"}.get(
                self.state.safety_mode, "ROBOT_EMERGENCY_STOP"),
            "safetymode": "Safetymode: NORMAL", "programstate": "STOPPED <unnamed>",
            "running": f"Program running: {'true' if self.state.runtime_state == RUNTIME_PLAYING else 'false'}",
            "stop": "Stopped", "power on": "Powering on", "brake release": "Brake releasing",
            "close safety popup": "closing safety popup",
            "unlock protective stop": "Protective stop releasing",
            "get serial number": "20265000000", "get robot model": "UR10",
        }
        if low == "stop":
            with self.lock:
                self.state.runtime_state = RUNTIME_STOPPED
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
            if self.state.safety_bits != SAFETY_NORMAL:
                return  # a stopped arm does not start programs
            self.state.runtime_state = RUNTIME_PLAYING
            self._cmd_active = 0
            self.state.out_int[0] = cs.READY


def _nan_like(t, v):
    if t == "DOUBLE":
        return float("nan")
    if t in ("VECTOR6D", "VECTOR3D"):
        return [float("nan")] * len(v)
    return v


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
    """`python -m blindjax.hardware.emulator [scene=PATH] [host=127.0.0.1]` (key=value, as the
    runner's overrides; --scene/--host also work). Serves until Ctrl-C."""
    argv = sys.argv[1:] if argv is None else argv
    args = [f"--{a}" if "=" in a and not a.startswith("-") else a for a in argv]
    ap = argparse.ArgumentParser(description="loopback UR controller emulator")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--scene", default=None, help="scene YAML (blindjax.hardware.scene)")
    ns = ap.parse_args(args)
    scene = load_scene(ns.scene) if ns.scene else None
    cfg = EmulatorConfig(host=ns.host, **({"q_start": scene.q_start} if scene else {}))
    emu = ControllerEmulator(cfg, boxes=scene.emulator_boxes() if scene else ()).start()
    print(f"controller emulator on {ns.host}: RTDE 30004, dashboard 29999, script 30003"
          f"{'; scene ' + ns.scene if scene else ''}; Ctrl-C stops", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        emu.stop()


if __name__ == "__main__":
    main()


def _serve_process(config, boxes, conn):
    emu = ControllerEmulator(config, boxes=boxes).start()
    conn.send("ready")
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
            elif op == "get":
                with emu.lock:
                    conn.send({"commands": list(emu.commands), "dashboard": list(emu.dashboard_log),
                               "script": emu.script, "in_contact": emu.sim.in_contact(),
                               "q": emu.state.q.tolist(), "t": emu.state.t})
    except (EOFError, OSError):
        pass
    finally:
        emu.stop()
        conn.close()


class EmulatorProcess:
    """The emulator in a child process. ur-rtde's Python bindings hold the GIL while they block
    (its constructors wait for the controller's answers), so an emulator sharing the client's
    interpreter would deadlock (measured: the constructor never returned). Use as a context
    manager; `inject(fault)`, `snapshot()` -> {commands, dashboard, script, in_contact, q, t}."""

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
        self._conn.recv()
        return self

    def _ask(self, op, arg=None, timeout=10.0):
        self._conn.send((op, arg))
        if not self._conn.poll(timeout):
            raise TimeoutError(f"the controller emulator did not answer {op!r} within {timeout} s")
        return self._conn.recv()

    def inject(self, fault: str):
        if fault not in FAULTS:
            raise ValueError(f"fault {fault!r} is not one of {FAULTS}")
        self._ask("inject", fault)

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
