"""The emulator's settings (`EmulatorConfig`), the faults it can inject and its three ports."""

from __future__ import annotations

import dataclasses

from blindjax.errors import config_error
from blindjax.hardware import protocol as rt
from blindjax.robot import params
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


DEFAULT_CONFIG = EmulatorConfig()  # the default of ControllerEmulator and EmulatorProcess
