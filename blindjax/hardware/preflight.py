"""Pre-flight: what the controller reports before the first motion, against what the scene
declares. `backend=rtde` connects and runs it before anything is planned; any failed check
refuses the trial (`PreflightRefused`, every failed check named) before a motion is sent.

Checks (`failed_checks`):
  robot mode        RUNNING (7): powered, brakes released
  safety mode       NORMAL (1) and safety_status_bits normal: no protective, safeguard or
                    emergency stop, no reduced mode, no fault
  Remote Control    the dashboard's "is in remote control" is true (a controller in Local
                    mode must not take programs from the network)
  program           no program runs yet (ours is uploaded after the checks)
  speed scaling     the controller's speed_scaling and the pendant's speed slider are in
                    (0, 1] (0: every trajectory would hold and time out); a slider below 1 is
                    allowed (slower is safer) and recorded
  payload           within PAYLOAD_TOL_KG of the scene's `tool.payload_kg`, its centre of
                    gravity within COG_TOL_M of `tool.cog` (when the mass is not 0)
  TCP               within TCP_TOL_M / TCP_TOL_RAD of `tool.tcp` (read through the control
                    script's get_tcp_offset once the script runs)
blindjax does not set the payload or the TCP itself: they are safety settings of the
controller's installation, set at the pendant by the person responsible for the cell.
"""

from __future__ import annotations

import dataclasses
import socket

import numpy as np

from blindjax.hardware import protocol as rt
from blindjax.robot.tool import Tool

PAYLOAD_TOL_KG = 0.05
"""0.05 kg: at the flange's 0.12 m lever from wrist 2 that is 0.06 Nm, 3 % of the wrist
joints' 2 Nm detection threshold; UR's payload field takes 0.01 kg steps."""
COG_TOL_M = 0.01
TCP_TOL_M = 0.002
TCP_TOL_RAD = 0.01
DASHBOARD_PORT = 29999


@dataclasses.dataclass(frozen=True)
class Readings:
    """What the controller reported: robot_mode, safety_mode, safety_bits, runtime_state
    (codes of `protocol`), remote_control (None: the dashboard did not answer, `dashboard`
    says why), speed_scaling, speed_fraction, payload_kg, payload_cog (3,), tcp (6,) or None
    (not read yet), q (6,)."""

    robot_mode: int
    safety_mode: int
    safety_bits: int
    runtime_state: int
    remote_control: bool | None
    speed_scaling: float
    speed_fraction: float
    payload_kg: float
    payload_cog: tuple
    q: tuple
    tcp: tuple | None = None
    dashboard: str = ""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def read_receive(recv, remote_control: bool | None, dashboard: str = "") -> Readings:
    """The readings of a connected `rtde_receive.RTDEReceiveInterface` (its default outputs or
    the backend's, which include every field read here)."""
    return Readings(
        robot_mode=int(recv.getRobotMode()), safety_mode=int(recv.getSafetyMode()),
        safety_bits=int(recv.getSafetyStatusBits()), runtime_state=int(recv.getRuntimeState()),
        remote_control=remote_control, speed_scaling=float(recv.getSpeedScaling()),
        speed_fraction=float(recv.getTargetSpeedFraction()), payload_kg=float(recv.getPayload()),
        payload_cog=tuple(float(x) for x in recv.getPayloadCog()),
        q=tuple(float(x) for x in recv.getActualQ()), dashboard=dashboard)


def dashboard_query(host: str, command: str, port: int = DASHBOARD_PORT, timeout: float = 3.0) -> str:
    """One dashboard server command's answer line (UR's dashboard protocol: a greeting line,
    then one answer line per command line)."""
    with socket.create_connection((host, port), timeout=timeout) as sock:
        stream = sock.makefile("rwb")
        stream.readline()  # "Connected: Universal Robots Dashboard Server"
        stream.write(command.encode() + b"\n")
        stream.flush()
        return stream.readline().decode(errors="replace").strip()


def remote_control(host: str) -> tuple[bool | None, str]:
    """(is the controller in Remote Control?, the answer or the error); None when the
    dashboard server did not answer."""
    try:
        answer = dashboard_query(host, "is in remote control")
    except OSError as err:
        return None, f"the dashboard server ({host}:{DASHBOARD_PORT}) did not answer: {err}"
    return answer.strip().lower() == "true", answer


def failed_checks(r: Readings, tool: Tool) -> list[str]:
    """Every failed check (module docstring) as a sentence naming the value; [] when all pass."""
    out = []
    if r.robot_mode != rt.ROBOT_RUNNING:
        out.append(f"robot mode is {rt.ROBOT_MODES.get(r.robot_mode, r.robot_mode)} ({r.robot_mode}), "
                   "not RUNNING: power the arm on and release its brakes at the pendant")
    if r.safety_mode != rt.SAFETY_NORMAL or r.safety_bits != rt.safety_bits_of(rt.SAFETY_NORMAL):
        bits = [name for i, name in enumerate(rt.SAFETY_BITS) if r.safety_bits >> i & 1]
        out.append(f"safety mode is {rt.SAFETY_MODES.get(r.safety_mode, r.safety_mode)} "
                   f"({r.safety_mode}; safety_status_bits {r.safety_bits:#x}: {', '.join(bits) or 'none'}), "
                   "not NORMAL: clear the stop or fault at the pendant")
    if r.remote_control is None:
        out.append(r.dashboard)
    elif not r.remote_control:
        out.append(f"the controller is not in Remote Control (dashboard: {r.dashboard!r}): "
                   "switch the pendant to Remote Control")
    if r.runtime_state == rt.RUNTIME_PLAYING:
        out.append("a program is already running on the controller: stop it at the pendant")
    for name, value in (("speed scaling", r.speed_scaling), ("speed slider", r.speed_fraction)):
        if not (np.isfinite(value) and 0 < value <= 1):
            out.append(f"{name} is {value}, not in (0, 1]: every motion would hold and time out")
    if not np.all(np.isfinite(r.q)):
        out.append(f"the joint positions are not finite: {_fmt(r.q)}")
    if abs(r.payload_kg - tool.payload_kg) > PAYLOAD_TOL_KG:
        out.append(f"the controller's payload is {r.payload_kg:g} kg, the scene declares "
                   f"{tool.payload_kg:g} kg (tool.payload_kg): set the payload at the pendant or "
                   "correct the scene file")
    elif tool.payload_kg > 0 and np.max(np.abs(np.subtract(r.payload_cog, tool.cog))) > COG_TOL_M:
        out.append(f"the controller's payload centre of gravity is {_fmt(r.payload_cog)} m, "
                   f"the scene declares {_fmt(tool.cog)} m (tool.cog)")
    if r.tcp is not None:
        d = np.subtract(r.tcp, tool.tcp)
        if np.max(np.abs(d[:3])) > TCP_TOL_M or np.max(np.abs(d[3:])) > TCP_TOL_RAD:
            out.append(f"the controller's TCP offset is {_fmt(r.tcp)}, the scene declares "
                       f"{_fmt(tool.tcp)} (tool.tcp): set the TCP at the pendant or correct the scene file")
    return out


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in values) + "]"


__all__ = ["COG_TOL_M", "PAYLOAD_TOL_KG", "Readings", "TCP_TOL_M", "TCP_TOL_RAD", "dashboard_query",
           "failed_checks", "read_receive", "remote_control"]
