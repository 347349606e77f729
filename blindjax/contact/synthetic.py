"""Synthetic contact residuals: what the momentum observer reports for a held contact force.

A contact is a surface sample of the robot at q, touched by a force f of 10–60 N in the
friction cone around the sample's normal, rising linearly over 0–30 ms and then held;
τ_ext = Jᵀf. Each joint's residual follows the observer's discrete response
r_{k+1} = r_k + K dt (τ_ext + ε_k + b − r_k) with its gains (`robot.observer.ObserverConfig`),
white sensor noise ε (`robot.params.TORQUE_NOISE_NM`: 0.5 Nm on J1–J3, 0.13 Nm on J4–J6) and a
constant model-error bias b ~ N(0, (m/3)²), m = [3.2, 3.9, 1.7, 0.6, 0.4, 0.3] Nm the largest
|r| the observer measured in free motion under the MJX backend's default model error. A contact
the observer does not detect within `max_s` is dropped; the window ends 0–350 ms after the
detection: early, during the rise (a stop that reacts at once), to late, settled (the MJX
backend's window ends its 0.3 s stop after the detection). The arm is held at q during the
window (at the planner's cautious speed it moves < 0.02 rad in 64 ms).

`observe` makes the residuals of given contacts (the loop's, in `experiments.contact_eval`);
`synthetic_contacts` draws the contacts too: q uniform over the joint limits, the link uniform
over 1..6, a sample of it, q̇ moving the sample into the contact; `free_motion_windows` is the
observer with no force, the data its noise model is fitted on (`residual_std`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

import blindjax.robot as robot_lib
from blindjax.contact.nnls import cone_rays
from blindjax.errors import config_error
from blindjax.robot import params
from blindjax.robot.observer import ObserverConfig

FREE_MOTION_RESIDUAL = (3.2, 3.9, 1.7, 0.6, 0.4, 0.3)  # robot.observer, max |r| under model error


@dataclasses.dataclass(frozen=True)
class SyntheticConfig:
    """Synthetic contacts (module docstring). window: samples per residual window. force_n:
    (low, high) force magnitude (N). rise_s: (low, high) force rise time. reaction_s: (low,
    high) time from detection to the window's end. mu: friction coefficient of the cone the
    force is drawn in. model_error: scale of the bias b (0 = none, 1 = the default).
    sensor_std: (6,) white torque noise (Nm). speed: joint-space speed (rad/s) of q̇.
    max_s: contacts not detected this long after the onset are dropped."""

    window: int = 32
    force_n: tuple[float, float] = (10.0, 60.0)
    rise_s: tuple[float, float] = (0.0, 0.03)
    reaction_s: tuple[float, float] = (0.0, 0.35)
    mu: float = 0.4
    model_error: float = 1.0
    sensor_std: tuple[float, ...] = params.TORQUE_NOISE_NM
    speed: float = 0.3
    max_s: float = 0.3

    def __post_init__(self):
        if not (isinstance(self.window, int) and self.window >= 1):
            raise config_error("window", self.window, "an int >= 1")
        for name in ("force_n", "rise_s", "reaction_s"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise config_error(name, getattr(self, name), "(low, high) with 0 <= low <= high")
        if not self.model_error >= 0 or not self.mu >= 0 or not self.speed > 0:
            raise config_error("model_error/mu/speed", (self.model_error, self.mu, self.speed),
                               ">= 0, >= 0, > 0")


@struct.dataclass(frozen=True)
class SyntheticContacts:
    """N contacts: q, qd (N, 6) at the stop; residual (N, W, 6) the observer's window; link
    (N,) int32 1..6; sample (N,) int32 surface-sample index; point, normal (N, 3) world;
    force (N, 3) the held force on the robot (N, world); since_onset (N,) seconds from the
    onset to the window's last sample."""

    q: jax.Array
    qd: jax.Array
    residual: jax.Array
    link: jax.Array
    sample: jax.Array
    point: jax.Array
    normal: jax.Array
    force: jax.Array
    since_onset: jax.Array


def link_of_sample(robot, sample) -> np.ndarray:
    return np.asarray(robot.surface_link)[sample]


def contact_geometry(robot, q, sample, rng, mu: float):
    """Per contact: points, normals (N, 3), a unit force direction in the friction cone (N, 3),
    τ_ext per newton (N, 6), the sample's linear Jacobian (N, 3, 6)."""
    n = q.shape[0]
    frames = np.asarray(jax.jit(robot_lib.link_frames)(robot, q))[np.arange(n), link_of_sample(
        robot, sample)]  # (N, 4, 4) the contacted link's frame
    point = np.einsum("nij,nj->ni", frames[:, :3, :3],
                      np.asarray(robot.surface_local)[sample]) + frames[:, :3, 3]
    normal = np.einsum("nij,nj->ni", frames[:, :3, :3], np.asarray(robot.surface_normal)[sample])
    jac = np.asarray(jax.vmap(robot_lib.point_jacobian, in_axes=(None, 0, 0, 0))(
        robot, q, robot.surface_link[sample], robot.surface_local[sample]))[:, :3]  # (N, 3, 6)
    # A unit force in the friction cone: a random convex combination of the pyramid's rays.
    rays = np.asarray(cone_rays(jnp.asarray(normal), mu, 4))  # (N, 4, 3)
    mix = rng.dirichlet(np.ones(4), n)
    direction = np.einsum("nk,nkc->nc", mix, rays)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    torque = np.einsum("nij,ni->nj", jac, direction)
    return point, normal, direction, torque, jac


def _response(torque, force, rng, config: SyntheticConfig, observer: ObserverConfig):
    """The observer's residual for each contact: (detected (M,) bool, windows (M, W, 6) of the
    detected ones, seconds from onset to each window's end)."""
    m = torque.shape[0]
    dt, gain = observer.dt, np.asarray(observer.gain)
    thr = np.asarray(observer.threshold)
    steps = int(round(config.max_s / dt))
    extra = np.asarray(config.reaction_s) / dt
    rise = rng.uniform(*config.rise_s, m)
    bias = config.model_error * rng.normal(size=(m, 6)) * np.asarray(FREE_MOTION_RESIDUAL) / 3
    end_extra = np.round(rng.uniform(*extra, m)).astype(int)
    horizon = steps + int(np.ceil(extra[1])) + 1
    lead = config.window  # samples of residual before the onset (noise and bias only)
    t = (np.arange(horizon + lead) - lead) * dt
    # sample k holds the force over [t_k, t_k + dt): full from t = 0 when rise = 0
    ramp = np.clip((t[None, :] + dt) / np.maximum(rise[:, None], dt), 0.0, 1.0) * (t[None, :] >= 0)
    tau = force[:, None, None] * ramp[..., None] * torque[:, None, :]  # (m, T, 6)
    tau += bias[:, None, :]
    tau += rng.normal(size=tau.shape) * np.asarray(config.sensor_std)
    # The observer's response, starting settled on the bias (it ran long before the onset).
    r = np.empty_like(tau)
    state = bias.copy()
    for k in range(tau.shape[1]):
        r[:, k] = state
        state = state + gain * dt * (tau[:, k] - state)
    fired = np.abs(r[:, lead:lead + steps]) > thr
    detected = fired.any(axis=(1, 2))
    first = lead + np.argmax(fired.any(axis=2), axis=1)
    end = first + end_extra  # the window's last sample
    ok = np.flatnonzero(detected)
    windows = np.stack([r[i, end[i] - config.window + 1:end[i] + 1] for i in ok]) \
        if len(ok) else np.zeros((0, config.window, 6))
    return detected, windows, (end[ok] - lead) * dt


def _pack(q, qd, windows, link, sample, point, normal, force, since) -> SyntheticContacts:
    f32 = np.float32
    return SyntheticContacts(q=jnp.asarray(q, f32), qd=jnp.asarray(qd, f32),
                             residual=jnp.asarray(windows, f32),
                             link=jnp.asarray(link, jnp.int32), sample=jnp.asarray(sample, jnp.int32),
                             point=jnp.asarray(point, f32), normal=jnp.asarray(normal, f32),
                             force=jnp.asarray(force, f32), since_onset=jnp.asarray(since, f32))


def observe(robot: robot_lib.Robot, q, sample, qd, seed: int,
            config: SyntheticConfig | None = None, observer: ObserverConfig | None = None,
            attempts: int = 8) -> tuple[SyntheticContacts, np.ndarray]:
    """The observer's residual windows for given contacts: q (N, 6), sample (N,) the touched
    surface sample, qd (N, 6) the motion into it. Each contact gets a random force, rise, bias,
    noise and reaction (module docstring), redrawn up to `attempts` times until detected.
    Returns (the detected contacts, (N,) bool which of the given ones they are)."""
    config = SyntheticConfig() if config is None else config
    observer = ObserverConfig() if observer is None else observer
    rng = np.random.default_rng(seed)
    q = np.asarray(q, np.float32)
    sample = np.asarray(sample)
    point, normal, direction, torque, _ = contact_geometry(robot, q, sample, rng, config.mu)
    windows = np.zeros((len(q), config.window, 6))
    force = np.zeros(len(q))
    since = np.zeros(len(q))
    done = np.zeros(len(q), bool)
    for _ in range(attempts):
        todo = np.flatnonzero(~done)
        if not len(todo):
            break
        f = rng.uniform(*config.force_n, len(todo))
        detected, w, s = _response(torque[todo], f, rng, config, observer)
        hit = todo[detected]
        windows[hit], force[hit], since[hit], done[hit] = w, f[detected], s, True
    keep = np.flatnonzero(done)
    return _pack(q[keep], np.asarray(qd, np.float32)[keep], windows[keep],
                 link_of_sample(robot, sample[keep]), sample[keep], point[keep], normal[keep],
                 force[keep, None] * direction[keep], since[keep]), done


def synthetic_contacts(robot: robot_lib.Robot, n: int, seed: int,
                       config: SyntheticConfig | None = None,
                       observer: ObserverConfig | None = None) -> SyntheticContacts:
    """n detected synthetic contacts (module docstring), deterministic in seed; config None =
    `SyntheticConfig()`, observer None = `ObserverConfig()` (its gains, dt and thresholds)."""
    config = SyntheticConfig() if config is None else config
    observer = ObserverConfig() if observer is None else observer
    rng = np.random.default_rng(seed)
    link_of = np.asarray(robot.surface_link)
    by_link = [np.flatnonzero(link_of == k) for k in range(1, 7)]
    kept, total = [], 0
    while total < n:
        m = min(2 * (n - total) + 16, 4096)  # (m, ~360, 6) float64 per round: <= 70 MB
        q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (m, 6))
        link = rng.integers(1, 7, m)
        sample = np.array([rng.choice(by_link[k - 1]) for k in link])
        point, normal, direction, torque, jac = contact_geometry(
            robot, q.astype(np.float32), sample, rng, config.mu)
        # q̇ such that the contact point moves into the obstacle (⟨n, ẋ⟩ > 0).
        qd = rng.normal(size=(m, 6))
        qd *= config.speed / np.linalg.norm(qd, axis=-1, keepdims=True)
        qd *= np.sign(np.einsum("nc,nc->n", normal, np.einsum("nij,nj->ni", jac, qd)))[:, None]
        force = rng.uniform(*config.force_n, m)
        detected, windows, since = _response(torque, force, rng, config, observer)
        ok = np.flatnonzero(detected)
        kept.append((q[ok], qd[ok], windows, link[ok], sample[ok], point[ok], normal[ok],
                     force[ok, None] * direction[ok], since))
        total += len(ok)
    return _pack(*[np.concatenate(x)[:n] for x in zip(*kept)])


def free_motion_windows(n: int, seed: int, config: SyntheticConfig | None = None,
                        observer: ObserverConfig | None = None) -> np.ndarray:
    """(n, W, 6) the observer's residual in free motion (no force): bias and filtered noise."""
    config = SyntheticConfig() if config is None else config
    observer = ObserverConfig() if observer is None else observer
    rng = np.random.default_rng(seed)
    bias = config.model_error * rng.normal(size=(n, 6)) * np.asarray(FREE_MOTION_RESIDUAL) / 3
    steps = 4 * config.window  # from settled on the bias: the noise's response reaches its own
    tau = bias[:, None, :] + rng.normal(size=(n, steps, 6)) * np.asarray(config.sensor_std)
    gain, dt = np.asarray(observer.gain), observer.dt
    r = np.empty_like(tau)
    state = bias.copy()
    for k in range(steps):
        r[:, k] = state
        state = state + gain * dt * (tau[:, k] - state)
    return r[:, -config.window:]


def residual_std(windows) -> tuple[float, ...]:
    """(6,) the per-joint standard deviation of residuals (..., 6) about zero: the likelihood's
    noise model fitted on free-motion windows (what the residual reads with no contact)."""
    r = np.asarray(windows, np.float64).reshape(-1, 6)
    return tuple(float(s) for s in np.sqrt(np.mean(np.square(r), axis=0)))


__all__ = ["FREE_MOTION_RESIDUAL", "SyntheticConfig", "SyntheticContacts", "contact_geometry",
           "free_motion_windows", "link_of_sample", "observe", "residual_std",
           "synthetic_contacts"]
