"""What the emulated controller reports: its state and the RTDE fields read from it.

`ControllerState` is written by the emulator's control thread under its lock; `OUTPUT_FIELDS`
maps every RTDE output the emulator serves to (type name, getter(state)). It covers what
ur-rtde 1.6.5 asks for: its control interface's recipe, this project's backend, and every
variable a default `RTDEReceiveInterface(host)` requests (payload_cog and payload_inertia
included), so that a user's own ur-rtde script dry-runs against the emulator too.
`input_type` gives the RTDE type of an input name (None: not served).
"""

from __future__ import annotations

import numpy as np

from blindjax.hardware import protocol as rt

TORQUE_CONSTANT = np.array([10.0, 10.70, 8.46, 9.00, 9.48, 10.12])  # Nm/A, FACTS.md
N_REGISTERS = 48
REPORTED = ("robot_mode", "safety_mode", "remote_control", "speed_scaling", "speed_fraction",
            "payload_kg", "payload_cog", "tcp")
"""The reported values a test may set apart from the emulated arm (`ControllerEmulator.report`)."""


class ControllerState:
    """What the RTDE outputs and the dashboard read. q, qd, q_ref, ..., tau_meas (6,) from the
    arm; tcp_pose (6,); the reported setup (REPORTED): robot_mode, safety_mode (and its
    safety_bits), remote_control, speed_scaling (the controller's trajectory scaling),
    speed_fraction (the pendant's speed slider), payload_kg, payload_cog (3,), tcp (6,);
    runtime_state; the registers out_int, out_double, in_int, in_double (48,); nan: every
    double reads NaN."""

    def __init__(self, tool, robot_mode: int, safety_mode: int, remote_control: bool,
                 speed_scaling: float):
        self.t = 0.0
        self.q = self.qd = self.q_ref = self.qd_ref = self.qdd_ref = self.tau_meas = np.zeros(6)
        self.tcp_pose = np.zeros(6)
        self.robot_mode, self.remote_control = int(robot_mode), bool(remote_control)
        self.set_safety_mode(safety_mode)
        self.speed_scaling, self.speed_fraction = float(speed_scaling), 1.0
        self.payload_kg, self.payload_cog = tool.payload_kg, np.asarray(tool.cog, np.float64)
        self.tcp = np.asarray(tool.tcp, np.float64)
        self.runtime_state = rt.RUNTIME_STOPPED
        self.out_int = np.zeros(N_REGISTERS, np.int64)
        self.out_double = np.zeros(N_REGISTERS)
        self.in_int = np.zeros(N_REGISTERS, np.int64)
        self.in_double = np.zeros(N_REGISTERS)
        self.nan = False

    def set_safety_mode(self, mode: int):
        self.safety_mode, self.safety_bits = int(mode), rt.safety_bits_of(mode)

    def status_bits(self) -> int:
        """robot_status_bits: bit 0 power on, bit 1 program running."""
        powered = self.robot_mode >= 4
        return int(powered) | (2 if self.runtime_state == rt.RUNTIME_PLAYING else 0)


def _field_table():
    """RTDE output field -> (type name, getter(state))."""
    d6, zero6 = "VECTOR6D", (lambda s: np.zeros(6))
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
        "actual_TCP_pose": (d6, lambda s: s.tcp_pose), "target_TCP_pose": (d6, lambda s: s.tcp_pose),
        "actual_TCP_speed": (d6, zero6), "target_TCP_speed": (d6, zero6),
        "actual_TCP_force": (d6, zero6), "ft_raw_wrench": (d6, zero6),
        "joint_temperatures": (d6, lambda s: np.full(6, 30.0)),
        "actual_joint_voltage": (d6, lambda s: np.full(6, 48.0)),
        "actual_execution_time": ("DOUBLE", lambda s: 0.0001),
        "robot_mode": ("INT32", lambda s: s.robot_mode),
        "joint_mode": ("VECTOR6INT32", lambda s: [253] * 6),
        "safety_mode": ("INT32", lambda s: s.safety_mode),
        "safety_status": ("INT32", lambda s: s.safety_mode),
        "runtime_state": ("UINT32", lambda s: s.runtime_state),
        "robot_status_bits": ("UINT32", lambda s: s.status_bits()),
        "safety_status_bits": ("UINT32", lambda s: s.safety_bits),
        "speed_scaling": ("DOUBLE", lambda s: s.speed_scaling),
        "target_speed_fraction": ("DOUBLE", lambda s: s.speed_fraction),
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
        "tool_temperature": ("DOUBLE", lambda s: 30.0),
        "payload": ("DOUBLE", lambda s: s.payload_kg),
        "payload_cog": ("VECTOR3D", lambda s: s.payload_cog),
        "payload_inertia": (d6, zero6),  # a point mass: no inertia of its own
    }
    for i in range(N_REGISTERS):
        t[f"output_int_register_{i}"] = ("INT32", lambda s, i=i: int(s.out_int[i]))
        t[f"output_double_register_{i}"] = ("DOUBLE", lambda s, i=i: float(s.out_double[i]))
    return t


OUTPUT_FIELDS = _field_table()


def input_type(name: str) -> str | None:
    """The RTDE type of input `name` (registers and the few named inputs), None if unknown."""
    for prefix, kind in (("input_int_register_", "INT32"), ("input_double_register_", "DOUBLE"),
                         ("input_bit_register_", "BOOL")):
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return kind
    named = {"speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
             "external_force_torque": "VECTOR6D"}
    if name in named:
        return named[name]
    if name in ("standard_digital_output_mask", "standard_digital_output",
                "configurable_digital_output_mask", "configurable_digital_output",
                "tool_digital_output_mask", "tool_digital_output"):
        return "UINT8"
    return None


def nan_like(type_name: str, value):
    """What a field reads under the `nan` fault: NaN in every double."""
    if type_name == "DOUBLE":
        return float("nan")
    if type_name in ("VECTOR6D", "VECTOR3D"):
        return [float("nan")] * len(value)
    return value


__all__ = ["ControllerState", "N_REGISTERS", "OUTPUT_FIELDS", "REPORTED", "TORQUE_CONSTANT",
           "input_type", "nan_like"]
