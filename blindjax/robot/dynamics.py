"""The arm's rigid-body dynamics for the momentum observer and the physics backends.

`ArmDynamics` holds the arm-only MjModel's inertial parameters (`blindjax.robot.mjcf`, joint
damping moved into `friction`, actuators removed: torques enter as `qfrc_applied`) and
evaluates M and b by recursive Newton–Euler in pure JAX (tested against `mj_fullM` and
`qfrc_bias` of MuJoCo's C engine). It needs only the robot model, so it lives with the robot
and every stage that reads joint torques (the observer, the MJX backend, the hardware
backends) imports it from here.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from blindjax.errors import config_error
from blindjax.robot.mjcf import mjcf_xml

DOF = 6
# UR10e joint friction (Mamedov & Mikhel 2020, FACTS.md): viscous Nm·s/rad, Coulomb Nm.
VISCOUS = (21.3, 20.2, 10.4, 3.6, 2.5, 3.0)
COULOMB = (12.6, 13.3, 5.0, 2.0, 2.7, 2.3)
COULOMB_VELOCITY = 0.1
"""rad/s scale of the Coulomb term's tanh: its slope Fc/ε must stay explicit-Euler stable on the
lightest joint (wrist 3: M ≈ 0.1 kg·m² of armature, 2.3/0.1/0.1 · dt = 0.46 < 2 at 2 ms)."""


def arm_mjmodel(robot, timestep: float = 0.002, world_xml: str = "",
                top_xml: str = "") -> mujoco.MjModel:
    """The arm's MjModel from `blindjax.robot.mjcf` (plus an optional worldbody fragment and
    top-level elements such as `<custom>`),
    with its position actuators removed and joint damping zeroed: torques are applied through
    `qfrc_applied`, friction through `ArmDynamics.friction`. Semi-implicit Euler integration
    (no implicit damping term that an observer would have to mirror)."""
    xml = mjcf_xml(robot, world_xml, timestep)
    xml = re.sub(r"<actuator>.*?</actuator>", "", xml, flags=re.S)
    xml = xml.replace('integrator="implicitfast"', 'integrator="Euler"')
    xml = xml.replace("</mujoco>", top_xml + "\n</mujoco>")
    model = mujoco.MjModel.from_xml_string(xml)
    model.dof_damping[:] = 0.0
    return model


@struct.dataclass(frozen=True)
class ArmDynamics:
    """A rigid-body model of the 6-link serial arm, read from its MjModel (so it is MuJoCo's
    model, evaluated by a pure-JAX recursive Newton–Euler: on the 2-core CPU, MJX's smooth
    pipeline took 37 s to compile and 7 ms per call for M, b and Ṁq̇; this takes ~1 s / 0.1 ms).

    Every joint is a hinge about its body's local z at the body origin (`robot.mjcf`).
    base_pos (3,), base_rot (3, 3): the fixed base body. pos (6, 3), rot (6, 3, 3): each link
    body in its parent. com (6, 3), inertia_rot (6, 3, 3), inertia (6, 3): CoM, principal axes
    and moments in the body frame. mass (6,). armature (6,). gravity (3,).
    viscous, coulomb: (6,) joint friction f(q̇) = viscous q̇ + coulomb tanh(q̇ / COULOMB_VELOCITY).
    """

    base_pos: jax.Array
    base_rot: jax.Array
    pos: jax.Array
    rot: jax.Array
    com: jax.Array
    inertia_rot: jax.Array
    inertia: jax.Array
    mass: jax.Array
    armature: jax.Array
    gravity: jax.Array
    viscous: jax.Array
    coulomb: jax.Array


def _quat_mat(quat) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, np.float64))
    return out.reshape(3, 3)


def dynamics_of(mj: mujoco.MjModel, *, friction_scale=1.0) -> ArmDynamics:
    """The `ArmDynamics` of an MjModel built by `arm_mjmodel` (bodies: world, base, 6 links)."""
    base = mj.body("base").id
    links = np.arange(base + 1, base + 1 + DOF)
    if mj.nv != DOF or not np.all(mj.body_parentid[links] == links - 1):
        raise ValueError(f"dynamics_of needs a 6-hinge serial arm after body 'base', got nv={mj.nv}")
    scale_f = np.broadcast_to(np.asarray(friction_scale, np.float64), (DOF,))
    f32 = lambda x: jnp.asarray(np.asarray(x, np.float64), jnp.float32)  # noqa: E731
    return ArmDynamics(
        base_pos=f32(mj.body_pos[base]), base_rot=f32(_quat_mat(mj.body_quat[base])),
        pos=f32(mj.body_pos[links]), rot=f32([_quat_mat(mj.body_quat[b]) for b in links]),
        com=f32(mj.body_ipos[links]), inertia_rot=f32([_quat_mat(mj.body_iquat[b]) for b in links]),
        inertia=f32(mj.body_inertia[links]), mass=f32(mj.body_mass[links]),
        armature=f32(mj.dof_armature), gravity=f32(mj.opt.gravity),
        viscous=f32(np.asarray(VISCOUS) * scale_f), coulomb=f32(np.asarray(COULOMB) * scale_f))


def add_payload(mj: mujoco.MjModel, mass: float, cog) -> mujoco.MjModel:
    """`mj` (an `arm_mjmodel`) with a point mass of `mass` kg at `cog` (3,) in the flange frame
    (DH frame 6, site `dh6`) merged into the last link's inertial (mass, centre of mass,
    principal inertia about it by the parallel-axis theorem), in place; returned for chaining.
    A point mass is what UR's payload setting describes when no inertia is given. The merged
    body is the same rigid body MuJoCo makes of a jointless child body holding that mass."""
    mass = float(mass)
    cog = np.asarray(cog, np.float64)
    if not (np.isfinite(mass) and mass >= 0) or cog.shape != (3,) or not np.all(np.isfinite(cog)):
        raise config_error("payload", (mass, cog.tolist()), "a mass >= 0 kg and a finite cog (3,)")
    if mass == 0.0:
        return mj
    site = mj.site("dh6").id
    body = int(mj.site_bodyid[site])
    point = mj.site_pos[site] + _quat_mat(mj.site_quat[site]) @ cog  # in the body's frame
    m0, c0 = float(mj.body_mass[body]), mj.body_ipos[body].copy()
    r0 = _quat_mat(mj.body_iquat[body])
    total = m0 + mass
    com = (m0 * c0 + mass * point) / total

    def about_com(m, d):  # a point mass m at offset d from the new centre of mass
        return m * (d @ d * np.eye(3) - np.outer(d, d))

    inertia = (r0 * mj.body_inertia[body]) @ r0.T + about_com(m0, c0 - com) + about_com(mass, point - com)
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    mj.body_mass[body], mj.body_ipos[body] = total, com
    mj.body_iquat[body], mj.body_inertia[body] = quat, moments
    return mj


def scaled_arm(robot, *, mass_scale=1.0, inertia_scale=1.0, timestep: float = 0.002,
               world_xml: str = "", top_xml: str = "") -> mujoco.MjModel:
    """`arm_mjmodel` with link masses and rotational inertias scaled (scalars or (6,))."""
    mj = arm_mjmodel(robot, timestep, world_xml, top_xml)
    scale_m = np.broadcast_to(np.asarray(mass_scale, np.float64), (DOF,))
    scale_i = np.broadcast_to(np.asarray(inertia_scale, np.float64), (DOF,))
    for name, sc in (("mass_scale", scale_m), ("inertia_scale", scale_i)):
        if not np.all(np.isfinite(sc) & (sc > 0)):
            raise config_error(name, sc.tolist(), "finite and > 0")
    links = np.arange(mj.body("base").id + 1, mj.body("base").id + 1 + DOF)
    mj.body_mass[links] *= scale_m
    mj.body_inertia[links] *= scale_i[:, None]
    return mj


def arm_dynamics(robot, *, mass_scale=1.0, inertia_scale=1.0, friction_scale=1.0,
                 timestep: float = 0.002, tool=None) -> ArmDynamics:
    """The arm's dynamics with link masses, rotational inertias and friction scaled per link /
    joint (scalars or (6,)): 1 = the nominal UR10e of `blindjax.robot.params`; `tool` (a
    `blindjax.robot.tool.Tool`) adds its payload (`add_payload`)."""
    scale_f = np.broadcast_to(np.asarray(friction_scale, np.float64), (DOF,))
    if not np.all(np.isfinite(scale_f) & (scale_f > 0)):
        raise config_error("friction_scale", scale_f.tolist(), "finite and > 0")
    mj = scaled_arm(robot, mass_scale=mass_scale, inertia_scale=inertia_scale, timestep=timestep)
    if tool is not None:
        add_payload(mj, tool.payload_kg, tool.cog)
    return dynamics_of(mj, friction_scale=scale_f)


def _rot_z(angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def inverse_dynamics(dyn: ArmDynamics, q, qd, qdd, gravity: bool = True) -> jax.Array:
    """τ = M(q) q̈ + C(q, q̇) q̇ + g(q) (6,) by recursive Newton–Euler in the world frame
    (armature included; gravity=False drops g)."""
    hi = jax.lax.Precision.HIGHEST
    mv = lambda m, v: jnp.matmul(m, v, precision=hi)  # noqa: E731
    rot, p = dyn.base_rot, dyn.base_pos
    w = jnp.zeros(3)
    wd = jnp.zeros(3)
    acc = -dyn.gravity if gravity else jnp.zeros(3)  # base acceleration: gravity as a lift
    frames = []
    for i in range(DOF):
        p_new = p + mv(rot, dyn.pos[i])
        acc = acc + jnp.cross(wd, p_new - p) + jnp.cross(w, jnp.cross(w, p_new - p))
        rot = jnp.matmul(jnp.matmul(rot, dyn.rot[i], precision=hi), _rot_z(q[i]), precision=hi)
        z = rot[:, 2]
        wd = wd + z * qdd[i] + jnp.cross(w, z * qd[i])
        w = w + z * qd[i]
        c = mv(rot, dyn.com[i])
        a_c = acc + jnp.cross(wd, c) + jnp.cross(w, jnp.cross(w, c))
        ri = jnp.matmul(rot, dyn.inertia_rot[i], precision=hi)
        inertia = jnp.matmul(ri * dyn.inertia[i], ri.T, precision=hi)
        force = dyn.mass[i] * a_c
        torque = mv(inertia, wd) + jnp.cross(w, mv(inertia, w))
        frames.append((p_new, z, c, force, torque))
        p = p_new
    f_next, n_next, p_next = jnp.zeros(3), jnp.zeros(3), None
    tau = [None] * DOF
    for i in reversed(range(DOF)):
        p_i, z, c, force, torque = frames[i]
        n = torque + jnp.cross(c, force) + n_next
        if p_next is not None:
            n = n + jnp.cross(p_next - p_i, f_next)
        f_next, n_next, p_next = force + f_next, n, p_i
        tau[i] = jnp.dot(n, z) + dyn.armature[i] * qdd[i]
    return jnp.stack(tau)


def mass_matrix(dyn: ArmDynamics, q) -> jax.Array:
    """M(q) (6, 6), armature included (as MuJoCo's `mj_fullM`): column j = RNEA(q, 0, e_j)."""
    zero = jnp.zeros(DOF)
    cols = jax.vmap(lambda e: inverse_dynamics(dyn, q, zero, e, gravity=False))(jnp.eye(DOF))
    m = cols.T
    return 0.5 * (m + m.T)


def bias_force(dyn: ArmDynamics, q, qd) -> jax.Array:
    """b(q, q̇) = C(q, q̇) q̇ + g(q) (6,), MuJoCo's `qfrc_bias`."""
    return inverse_dynamics(dyn, q, qd, jnp.zeros(DOF))


def friction(dyn: ArmDynamics, qd) -> jax.Array:
    """Joint friction torque f(q̇) (6,), opposing motion when subtracted."""
    return dyn.viscous * qd + dyn.coulomb * jnp.tanh(qd / COULOMB_VELOCITY)


@struct.dataclass(frozen=True)
class ArmTerms:
    """Dynamics at one state: mass (6, 6) M(q); bias (6,) C q̇ + g; beta (6,) g − Cᵀq̇ =
    bias − Ṁq̇; friction (6,) f(q̇)."""

    mass: jax.Array
    bias: jax.Array
    beta: jax.Array
    friction: jax.Array


def arm_terms(dyn: ArmDynamics, q, qd) -> ArmTerms:
    """M, b, β and f at (q, q̇); Ṁq̇ is one JVP of M(q) along q̇."""
    mass, mass_dot = jax.jvp(lambda x: mass_matrix(dyn, x), (q,), (qd,))
    bias = bias_force(dyn, q, qd)
    return ArmTerms(mass=mass, bias=bias, beta=bias - mass_dot @ qd, friction=friction(dyn, qd))


__all__ = ["ArmDynamics", "ArmTerms", "COULOMB", "COULOMB_VELOCITY", "DOF", "VISCOUS",
           "add_payload", "arm_dynamics", "arm_mjmodel", "arm_terms", "bias_force", "dynamics_of", "friction",
           "inverse_dynamics", "mass_matrix", "scaled_arm"]
