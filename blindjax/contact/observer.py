"""The generalized-momentum observer (De Luca et al.; the paper's Sec. IV-A), discrete time.

With p = M(q) q̇ the residual is

    r_k = K_O (p_k − p_0 − Σ_{j<k} (τ_j − f(q̇_j) − β_j + r_j) dt),   β = g − Cᵀq̇ = b − Ṁq̇,

where b = C q̇ + g is MuJoCo's `qfrc_bias`, Ṁq̇ one JVP of M(q) along q̇, and f(q̇) the
modelled joint friction (viscous + smoothed Coulomb; the paper folds it into τ). Each joint is a
first-order lag K/(s + K) of the external torque τ_ext (explicit Euler: K dt < 2). M, b, f come
from the *observer's* model (`ArmDynamics`), which may differ from the simulated arm.

`ArmDynamics` holds the arm-only MjModel's inertial parameters (`blindjax.robot.mjcf`, joint
damping moved into `friction`, actuators removed: torques enter as `qfrc_applied`) and
evaluates M and b by recursive Newton–Euler in pure JAX (tested against `mj_fullM` and
`qfrc_bias` of MuJoCo's C engine).

Default gains and thresholds (`ObserverConfig`):
  gain K_O = [90, 50, 50, 90, 90, 40] 1/s, the UR10e gains of ext_observer (FACTS.md): time
    constants 11–25 ms, K dt ≤ 0.18 at 500 Hz.
  threshold = [6, 6, 4, 2, 2, 2] Nm. White torque noise σ at dt passes the lag as
    σ √(K dt / 2): 0.5 Nm → 0.11–0.15 Nm on J1–J3, 0.13 Nm → 0.026–0.04 Nm on J4–J6, so noise
    alone sits > 13σ below them. The rest is model error: with the MJX backend's default
    error (masses ±2 %, inertias ±10 %, friction ±10 %) the largest |r| over 64 s of free
    motion at 0.3 rad/s (C-engine arm, tests/contact/test_observer.py) was measured at
    [2.4, 2.5, 1.3, 0.44, 0.50, 0.40] Nm; the thresholds are 2.5–5× that.
"""

from __future__ import annotations

import dataclasses
import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from blindjax import errors
from blindjax.errors import config_error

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
    from blindjax.robot.mjcf import mjcf_xml

    xml = mjcf_xml(robot, world_xml, timestep)
    xml = re.sub(r"<actuator>.*?</actuator>", "", xml, flags=re.S)
    xml = xml.replace('integrator="implicitfast"', 'integrator="Euler"')
    xml = xml.replace("</mujoco>", top_xml + "\n</mujoco>")
    model = mujoco.MjModel.from_xml_string(xml)
    model.dof_damping[:] = 0.0
    return model


def _vec(name: str, value, n: int = DOF) -> tuple[float, ...]:
    arr = np.broadcast_to(np.asarray(value, np.float64), (n,))
    if not np.all(np.isfinite(arr)):
        raise config_error(name, value, "finite")
    return tuple(float(x) for x in arr)


@dataclasses.dataclass(frozen=True)
class ObserverConfig:
    """gain: (6,) K_O (1/s). threshold: (6,) detection thresholds on |r_j| (Nm). dt: sample
    period (s). The module docstring gives the defaults' reasons."""

    gain: tuple[float, ...] = (90.0, 50.0, 50.0, 90.0, 90.0, 40.0)
    threshold: tuple[float, ...] = (6.0, 6.0, 4.0, 2.0, 2.0, 2.0)
    dt: float = 0.002

    def __post_init__(self):
        object.__setattr__(self, "gain", _vec("gain", self.gain))
        object.__setattr__(self, "threshold", _vec("threshold", self.threshold))
        if not self.dt > 0:
            raise config_error("dt", self.dt, "> 0")
        if not all(k > 0 for k in self.gain):
            raise config_error("gain", self.gain, "> 0 on every joint")
        if not all(k * self.dt < 2.0 for k in self.gain):
            raise config_error("gain", self.gain, f"< 2/dt = {2.0 / self.dt:g} (explicit Euler)")
        if not all(t > 0 for t in self.threshold):
            raise config_error("threshold", self.threshold, "> 0 on every joint")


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
                 timestep: float = 0.002) -> ArmDynamics:
    """The arm's dynamics with link masses, rotational inertias and friction scaled per link /
    joint (scalars or (6,)): 1 = the nominal UR10e of `blindjax.robot.params`."""
    scale_f = np.broadcast_to(np.asarray(friction_scale, np.float64), (DOF,))
    if not np.all(np.isfinite(scale_f) & (scale_f > 0)):
        raise config_error("friction_scale", scale_f.tolist(), "finite and > 0")
    mj = scaled_arm(robot, mass_scale=mass_scale, inertia_scale=inertia_scale, timestep=timestep)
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


@struct.dataclass(frozen=True)
class ObserverState:
    """predicted (6,) the model's momentum p_0 + Σ_{j<k} (τ_j − f_j − β_j + r_j) dt (kept
    as one sum, not p_0 and an integral that grows with gravity × time: in float32 the
    residual would lose ~K·ulp(∫g dt) ≈ 0.04 Nm after a minute); residual (6,) r_k;
    detected bool (latched); step int32 samples seen; detect_step int32 the sample at which
    |r| first exceeded the threshold (-1: not yet)."""

    predicted: jax.Array
    residual: jax.Array
    detected: jax.Array
    step: jax.Array
    detect_step: jax.Array


def observer_init(dyn: ArmDynamics, q, qd) -> ObserverState:
    """The observer at the first sample (q, q̇): p_0 = M(q) q̇, r = 0."""
    p0 = mass_matrix(dyn, q) @ qd
    return ObserverState(predicted=p0, residual=jnp.zeros((DOF,), jnp.float32), detected=jnp.bool_(False),
                         step=jnp.int32(0), detect_step=jnp.int32(-1))


def observer_update(config: ObserverConfig, state: ObserverState, terms: ArmTerms, qd,
                    tau) -> ObserverState:
    """One sample from precomputed `terms` at (q_k, q̇_k) and the measured torque τ_k (6,):
    r_k from p_k, then the integral advanced by sample k (pure; vmap it over scenes)."""
    gain = jnp.asarray(config.gain, jnp.float32)
    thr = jnp.asarray(config.threshold, jnp.float32)
    p = terms.mass @ qd
    r = gain * (p - state.predicted)
    predicted = state.predicted + (tau - terms.friction - terms.beta + r) * config.dt
    fire = jnp.any(jnp.abs(r) > thr)
    first = fire & ~state.detected
    return ObserverState(predicted=predicted, residual=r,
                         detected=state.detected | fire, step=state.step + 1,
                         detect_step=jnp.where(first, state.step, state.detect_step))


def observer_step(dyn: ArmDynamics, config: ObserverConfig, state: ObserverState, q, qd,
                  tau) -> ObserverState:
    """One sample (q, q̇, τ) (6,) each -> the next state (pure, jit- and vmap-able)."""
    return observer_update(config, state, arm_terms(dyn, q, qd), qd, tau)


def run_observer(dyn: ArmDynamics, config: ObserverConfig, q, qd, tau):
    """The observer over a recorded window: q, qd, tau (T, 6) -> (residuals (T, 6), final
    state). Raises ValueError for wrong shapes or non-finite samples (when concrete)."""
    for name, v in (("q", q), ("qd", qd), ("tau", tau)):
        errors.check_shape_tail(name, v, (DOF,))
        errors.check_finite(name, v)
    q, qd, tau = (jnp.asarray(x, jnp.float32) for x in (q, qd, tau))
    if not q.shape == qd.shape == tau.shape or q.ndim != 2:
        raise ValueError(f"q, qd, tau must share one shape (T, 6), got {q.shape}, {qd.shape}, "
                         f"{tau.shape}")

    def body(state, x):
        state = observer_step(dyn, config, state, *x)
        return state, state.residual

    state, res = jax.lax.scan(body, observer_init(dyn, q[0], qd[0]), (q, qd, tau))
    return res, state


__all__ = ["ArmDynamics", "ArmTerms", "ObserverConfig", "ObserverState", "arm_dynamics",
           "arm_mjmodel", "arm_terms", "bias_force", "dynamics_of", "friction",
           "inverse_dynamics", "mass_matrix", "scaled_arm",
           "observer_init", "observer_step", "observer_update", "run_observer"]
