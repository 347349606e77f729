"""The emulator's arm: a MuJoCo (C engine) UR10e among boxes, its trajectory generator and a
computed-torque joint controller, stepped by the emulator at the controller's rate.

`arm_mjmodel` is the MJX backend's MJCF; a payload on the flange is merged into the last link
(`blindjax.robot.dynamics.add_payload`), in the simulated arm and in its controller's model
alike (a real controller is told its payload). The controller: nominal model + modelled
friction (which the simulated arm also feels), PD gains kp, kd on the reference. The measured
torque is the commanded one plus white noise (actual_current = τ / K, K from FACTS.md).
References: a rest-to-rest trapezoid for movej (the leading joint at the given speed, as UR's
movej), a straight line over `time` for servoj, a deceleration at a given rate for every stop.
"""

from __future__ import annotations

import mujoco
import numpy as np

from blindjax.robot.dynamics import COULOMB, COULOMB_VELOCITY, VISCOUS, add_payload, arm_mjmodel
from blindjax.robot.tool import Tool


def _rotvec(mat: np.ndarray) -> np.ndarray:
    """The rotation vector (3,) of a rotation matrix (3, 3)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat).reshape(-1))
    if quat[0] < 0:
        quat = -quat
    s = np.linalg.norm(quat[1:])
    return np.zeros(3) if s < 1e-12 else quat[1:] / s * 2.0 * np.arctan2(s, quat[0])


def _rotation(rotvec) -> np.ndarray:
    rotvec = np.asarray(rotvec, np.float64)
    angle = np.linalg.norm(rotvec)
    quat = np.array([1.0, 0, 0, 0]) if angle < 1e-12 else np.concatenate(
        [[np.cos(angle / 2)], np.sin(angle / 2) * rotvec / angle])
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


class EmulatedArm:
    """The MuJoCo arm and its trajectory generator (one thread steps it). boxes: [{center,
    half_extents}]; tool: the payload it carries (its TCP only shapes `tcp_pose`)."""

    def __init__(self, robot, boxes, frequency: float, kp: float, kd: float, torque_noise,
                 q_start, tool: Tool | None = None):
        tool = Tool() if tool is None else tool
        world = "\n".join(
            f'    <geom class="world" type="box" pos="{" ".join(map(str, b["center"]))}" '
            f'size="{" ".join(map(str, b["half_extents"]))}"/>' for b in boxes)
        self.model = add_payload(arm_mjmodel(robot, 1.0 / frequency, world), tool.payload_kg, tool.cog)
        self.data = mujoco.MjData(self.model)
        self.kp, self.kd, self.noise = kp, kd, np.asarray(torque_noise, np.float64)
        self.rng = np.random.default_rng(0)
        self.data.qpos[:] = q_start
        mujoco.mj_forward(self.model, self.data)
        self.flange = self.model.site("dh6").id
        self.q_ref = np.array(q_start, float)
        self.qd_ref = np.zeros(6)
        self.qdd_ref = np.zeros(6)
        self.traj = None  # ("move", ...), ("servo", ...) or ("stop", decel)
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
        """Decelerate the reference to rest at `decel` rad/s² (the leading joint's rate)."""
        self.traj = ("stop", decel)

    def moving(self) -> bool:
        return self.traj is not None

    def speed(self) -> float:
        """The largest joint speed |q̇| (rad/s)."""
        return float(np.max(np.abs(self.data.qvel)))

    def tcp_pose(self, tcp) -> np.ndarray:
        """actual_TCP_pose (6,): the TCP (flange frame offset `tcp`) in the base frame, x, y, z
        and a rotation vector."""
        rot = self.data.site_xmat[self.flange].reshape(3, 3)
        pos = self.data.site_xpos[self.flange] + rot @ np.asarray(tcp[:3])
        return np.concatenate([pos, _rotvec(rot @ _rotation(tcp[3:]))])

    def _reference(self, dt):
        kind = None if self.traj is None else self.traj[0]
        if kind == "move":
            _, t0, q0, u, length, v, a = self.traj
            s, sd, sdd = trapezoid(self.t - t0, length, v, a)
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
            lead = np.max(np.abs(self.qd_ref))
            if lead <= self.traj[1] * dt:
                self.qd_ref, self.qdd_ref, self.traj = np.zeros(6), np.zeros(6), None
            else:  # every joint slows in proportion: the path is kept, the leading joint at decel
                self.qdd_ref = -self.qd_ref / lead * self.traj[1]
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
        qdd = self.qdd_ref + self.kp * (self.q_ref - d.qpos) + self.kd * (self.qd_ref - d.qvel)
        tau = mass @ qdd + d.qfrc_bias + self.friction(d.qvel)
        d.qfrc_applied[:] = tau - self.friction(d.qvel)  # the arm's own friction eats some
        mujoco.mj_step(m, d)
        self.tau_meas = tau + self.rng.normal(0.0, self.noise)
        self.t += dt

    def in_contact(self) -> bool:
        return self.data.ncon > 0


def trapezoid(t, length, v, a):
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


__all__ = ["EmulatedArm", "trapezoid"]
