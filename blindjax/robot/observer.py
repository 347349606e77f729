"""The generalized-momentum observer (De Luca et al.; the paper's Sec. IV-A), discrete time.

With p = M(q) q̇ the residual is

    r_k = K_O (p_k − p_0 − Σ_{j<k} (τ_j − f(q̇_j) − β_j + r_j) dt),   β = g − Cᵀq̇ = b − Ṁq̇,

where b = C q̇ + g is MuJoCo's `qfrc_bias`, Ṁq̇ one JVP of M(q) along q̇, and f(q̇) the
modelled joint friction (viscous + smoothed Coulomb; the paper folds it into τ). Each joint is a
first-order lag K/(s + K) of the external torque τ_ext (explicit Euler: K dt < 2). M, b, f come
from the *observer's* model (`blindjax.robot.dynamics.ArmDynamics`), which may differ from the
simulated arm. The observer needs only that model and the joint signals, so it sits below every
stage that runs it online (the MJX backend, the hardware backends) and the localizers that read
its residual.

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

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from blindjax import errors
from blindjax.errors import config_error
from blindjax.robot.dynamics import DOF, ArmDynamics, ArmTerms, arm_terms, mass_matrix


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


__all__ = ["ObserverConfig", "ObserverState", "observer_init", "observer_step",
           "observer_update", "run_observer"]
