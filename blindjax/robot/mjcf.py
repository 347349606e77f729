"""An MJCF of the UR10e built from the DH table.

Body i (named after the link) has the frame DH(i-1) * Rz(q_i): its hinge sits at the body origin
about local z, which keeps the model readable by other tools (pytorch-kinematics reads joints at
body origins only). A site `dh{i}` at Tz(d_i) Tx(a_i) Rx(alpha_i) in body i is DH frame i, and
the link's geoms and inertia, given in DH frame i, are moved into body i by that offset. So the
sites' poses equal `link_frames`.
"""

from __future__ import annotations

import numpy as np

from blindjax.robot import params
from blindjax.robot.model import Robot

ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 2  # robot geoms collide with the world, not each other
WORLD_CONTYPE, WORLD_CONAFFINITY = 2, 1
LINK_NAMES = ("base", "shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


def _capsule_geoms(robot: Robot, link: int, indent: str, rot=None, pos=None):
    rot = np.eye(3) if rot is None else rot
    pos = np.zeros(3) if pos is None else pos
    out = []
    for k, a, b, r in zip(np.asarray(robot.capsule_link), np.asarray(robot.capsule_p0),
                          np.asarray(robot.capsule_p1), np.asarray(robot.capsule_radius)):
        if int(k) != link:
            continue
        a, b = rot @ a + pos, rot @ b + pos
        out.append(
            f'{indent}<geom class="robot" type="capsule" fromto="{_fmt(a)} {_fmt(b)}" '
            f'size="{float(r):.6g}"/>')
    return out


def robot_body_xml(robot: Robot, kp: float = 2000.0) -> tuple[str, str]:
    """(worldbody fragment, actuator fragment) for the arm; the base sits at the world origin."""
    a, d, al = (np.asarray(x, np.float64) for x in (robot.dh_a, robot.dh_d, robot.dh_alpha))
    lines = ['<body name="base" pos="0 0 0">', '  <site name="dh0" size="0.01"/>']
    lines += _capsule_geoms(robot, 0, "  ")
    indent = "  "
    prev_pos, prev_quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])  # body 1 sits at the base
    for i in range(6):
        c, s = np.cos(al[i]), np.sin(al[i])
        rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        pos = np.array([a[i], 0.0, d[i]])
        quat = np.array([np.cos(al[i] / 2), np.sin(al[i] / 2), 0.0, 0.0])
        lines.append(f'{indent}<body name="{LINK_NAMES[i + 1]}" pos="{_fmt(prev_pos)}" '
                     f'quat="{_fmt(prev_quat)}">')
        inner = indent + "  "
        lines.append(
            f'{inner}<inertial pos="{_fmt(rot @ params.COM[i] + pos)}" quat="{_fmt(quat)}" '
            f'mass="{params.MASS[i]:.6g}" diaginertia="{_fmt(params.INERTIA[i])}"/>')
        lines.append(
            f'{inner}<joint name="joint{i + 1}" axis="0 0 1" '
            f'range="{float(robot.q_min[i]):.9g} {float(robot.q_max[i]):.9g}"/>')
        lines += _capsule_geoms(robot, i + 1, inner, rot, pos)
        lines.append(f'{inner}<site name="dh{i + 1}" pos="{_fmt(pos)}" quat="{_fmt(quat)}" '
                     f'size="0.01"/>')
        prev_pos, prev_quat = pos, quat
        indent = inner
    for i in range(6, -1, -1):
        lines.append("  " * i + "</body>")
    act = [
        f'<position name="act{i + 1}" joint="joint{i + 1}" kp="{kp:.6g}" '
        f'kv="{0.1 * kp:.6g}" ctrlrange="{float(robot.q_min[i]):.9g} {float(robot.q_max[i]):.9g}" '
        f'forcerange="{-params.EFFORT[i]:.6g} {params.EFFORT[i]:.6g}"/>'
        for i in range(6)
    ]
    return "\n".join(lines), "\n".join(act)


def mjcf_xml(robot: Robot, world_xml: str = "", timestep: float = 0.002) -> str:
    """A complete MJCF: the arm plus an optional worldbody fragment (obstacles, cabinet)."""
    body, act = robot_body_xml(robot)
    return f"""<mujoco model="blindjax_{robot.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast"/>
  <default>
    <default class="robot">
      <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" rgba="0.7 0.72 0.75 1"/>
    </default>
    <default class="world">
      <geom contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}"/>
    </default>
    <joint damping="5" armature="0.1"/>
  </default>
  <visual><global offwidth="1280" offheight="960"/></visual>
  <worldbody>
    <light pos="0.5 -1 2.5" dir="0 0.3 -1" directional="true"/>
{body}
{world_xml}
  </worldbody>
  <actuator>
{act}
  </actuator>
</mujoco>
"""
