"""`contact=cpf`: the contact particle filter (Manuelli & Tedrake 2016, as the paper uses it).

One contact, one residual r, iterated updates. Particles are surface samples of the robot at
q. An update weights each particle by exp(−β_t ℓ/2) × its link's prior weight, with the
friction-cone likelihood QP ℓ = min_{α ≥ 0} ‖Lᵀ(JᵀVα − r)‖² (J: the point's linear Jacobian
(3, 6), V: the cone rays, Σ⁻¹ = LLᵀ; exact NNLS, `contact.nnls`), resamples (systematic),
perturbs each particle by N(0, σ_t²) in space and projects it to the nearest candidate sample
(which may change its link). σ_t shrinks geometrically from `motion_noise_m` to
`motion_noise_final_m` (wide steps leave the wrong side of the arm, narrow ones settle on the
1.8 cm sample spacing); the tempering β_t grows geometrically from `tempering_start` to 1 (an
annealed particle filter: early updates keep several basins alive; with residual noise drawn
from Σ it found 88–89 % of the contacts below within 2 cm, 84–87 % without, the exhaustive
search 89 %; noise-free it made no difference).

The estimate (`CPFConfig.estimate`). "elite", the default: the most likely particle seen in
any update (the elite), the weighted centroid of the last generation's particles on its link
within `cluster_radius_m` of it, snapped to that link's nearest candidate. "cluster", the
paper's: the centroid of the heaviest cluster of the last generation (the particles on one
link within `cluster_radius_m` of one of them), snapped likewise. Measured on noise-free
normal-force contacts on links 4–6 (fraction of estimates within 2 cm; exhaustive search over
all samples: 99 %): elite 97/96/94 %, cluster 87/84/85 % on three seeds of 100 contacts
(CPU, 2026-12-15): the last generation has spread along near-ties of ℓ that the elite
remembers past. Two departures from Manuelli's filter,
each measured on 100 such contacts:
  - The first generation is drawn in proportion to exp(−b_L/2), a bound the residual itself
    gives: a particle on link L leaves the torque of joints L+1..6 unexplained, so
    ℓ ≥ b_L = Σ_{j>L} (r_j/σ_j)². Uniform draws: 90–94 % (links 1–3 hold 2659 of the 3231
    samples, so few first-generation particles land on the wrist).
  - The elite is kept: the filter has no memory, and on one residual the generations drift
    along near-ties of ℓ away from the exact basin once found. Without it: 90–91 %.

The paper's refinements restrict the candidate samples:
  admissible: the surface moves into the contact, ⟨n(x), ẋ(q, q̇)⟩ > 0 (n outward), needs q̇;
  unexplored: the contact is not in a voxel known to be free, needs known_free and its grid.
    Tested `unexplored_probe_m` outward of the sample along its normal, on the obstacle's side:
    the sample's own voxel, on the robot's surface, is often one the motion certified free a
    moment before the contact (then a hard exclusion removes the answer), the obstacle's never;
  link_weights: (7,) per-link weights multiplying the likelihood (the learned link
    estimator's output; uniform by default; a zero weight excludes the link).
No candidate left (e.g. q̇ = 0 with `admissible`) gives valid = False.

A residual window (T, 6) is reduced to the mean of its last `residual_samples` rows (default
1: the last; all T where fewer). The momentum observer already low-pass filters τ_ext (time constant 1/K, 11–25
ms for the UR10e gains), so averaging again removes little noise but mixes in earlier samples
of the rise, when each joint has reached a different fraction (1 − e^{−K_j t}) of its torque and
the residual's direction is distorted; the last sample is the most developed one.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax import errors
from blindjax.contact import refinements
from blindjax.contact.nnls import MAX_RAYS, cone_rays, dot_last, nnls
from blindjax.contact.refinements import (
    N_LINKS,
    UNEXPLORED_PROBE_M,
    check_signals,
    link_prior,
    load_link_estimator,
    no_signals,
)
from blindjax.contracts import ContactEstimate, Execution
from blindjax.robot import params
from blindjax.world.grid import VoxelGrid, check_grid

ESTIMATES = ("elite", "cluster")
NO_SIGNALS = no_signals("cpf")


@dataclasses.dataclass(frozen=True)
class CPFConfig:
    """Settings of the contact particle filter.

    n_particles: particles (paper's real-world runs: 250). mu: friction coefficient of the
    cone (Manuelli: 0.4). n_rays: edges of the linearized cone (3..8). iterations: filter
    updates per estimate. motion_noise_m, motion_noise_final_m: σ (m) of the perturbation at
    the first and the last update (geometric in between; equal = constant). residual_std:
    (6,) per-joint std (Nm) of the residual, Σ = diag(residual_std²). tempering_start:
    exponent of the first update's likelihood (rises geometrically to 1). residual_samples:
    a (T, 6) window is reduced to the mean of its last this-many rows. cluster_radius_m:
    radius of the cluster whose centroid is the estimate. estimate: "elite" (the most likely
    particle seen, refined by its cluster) or "cluster" (the paper's: the centroid of the
    heaviest cluster of the last generation); module docstring. admissible, unexplored: the
    paper's refinements (module docstring); on by default, as in the paper.
    unexplored_probe_m: how far outward of a sample (m, along its normal) `unexplored` looks
    for known free space (0 = the sample's own voxel).
    link_estimator: the third refinement, used by `CPFLocalizer`: the learned link
    estimator's probabilities p_L reweight the particles by floor + (1 − floor) p_L
    (`contact.link_estimator`). link_estimator_checkpoint: its checkpoint directory ("" = the
    shipped results/checkpoints/link_estimator; relative paths from the repository root).
    link_estimator_floor: the floor, in (0, 1].
    """

    n_particles: int = 250
    mu: float = 0.4
    n_rays: int = 4
    iterations: int = 15
    motion_noise_m: float = 0.04
    motion_noise_final_m: float = 0.005
    tempering_start: float = 0.05
    residual_std: tuple[float, ...] = params.TORQUE_NOISE_NM
    residual_samples: int = 1
    cluster_radius_m: float = 0.025
    estimate: str = "elite"
    admissible: bool = True
    unexplored: bool = True
    unexplored_probe_m: float = UNEXPLORED_PROBE_M
    link_estimator: bool = True
    link_estimator_checkpoint: str = ""
    link_estimator_floor: float = 0.1

    def __post_init__(self):
        need = functools.partial(errors.require, self)
        whole, real = errors.is_int, errors.is_real
        need(whole(self.n_particles, 1), "n_particles", "an int >= 1")
        need(whole(self.iterations, 1), "iterations", "an int >= 1")
        need(real(self.motion_noise_m, 0.0, open_low=True), "motion_noise_m", "> 0 (m)")
        need(real(self.motion_noise_final_m, 0.0, open_low=True), "motion_noise_final_m",
             "> 0 (m)")
        need(real(self.tempering_start, 0.0, 1.0, open_low=True), "tempering_start", "in (0, 1]")
        need(real(self.cluster_radius_m, 0.0, open_low=True), "cluster_radius_m", "> 0 (m)")
        need(self.estimate in ESTIMATES, "estimate", f"one of {', '.join(ESTIMATES)}")
        refinements.check_settings(self, MAX_RAYS)

    def motion_noise(self) -> np.ndarray:
        """(iterations,) σ (m) of each update's perturbation, geometric from first to last."""
        return geometric(self.motion_noise_m, self.motion_noise_final_m, self.iterations)

    def tempering(self) -> np.ndarray:
        """(iterations,) exponent of each update's likelihood, geometric up to 1."""
        return geometric(self.tempering_start, 1.0, self.iterations)


def geometric(first: float, last: float, n: int) -> np.ndarray:
    """(n,) from first to last in equal ratios (first alone when n = 1)."""
    return first * (last / first) ** (np.arange(n) / max(n - 1, 1))


def surface_velocities(robot: robot_lib.Robot, q, qd) -> jax.Array:
    """(P, 3) world velocity ẋ = J(q) q̇ of every surface sample."""
    jac = jax.vmap(robot_lib.point_jacobian, in_axes=(None, None, 0, 0))(
        robot, q, robot.surface_link, robot.surface_local)
    return dot_last(jac[:, :3, :], qd[None, None, :])


def friction_cone_cost(robot: robot_lib.Robot, q, sample, normals, residual,
                       config: CPFConfig) -> jax.Array:
    """ℓ of each hypothesis: sample (N,) int surface-sample indices, normals (P, 3) world
    outward normals at q, residual (6,) -> (N,) min_{α ≥ 0} ‖Lᵀ(JᵀVα − r)‖²."""
    jac = jax.vmap(robot_lib.point_jacobian, in_axes=(None, None, 0, 0))(
        robot, q, robot.surface_link[sample], robot.surface_local[sample])[:, :3, :]  # (N, 3, 6)
    rays = cone_rays(normals[sample], config.mu, config.n_rays)  # (N, k, 3)
    a = dot_last(jnp.swapaxes(jac, -1, -2)[:, :, None, :], rays[:, None, :, :])  # (N, 6, k)
    std = jnp.asarray(config.residual_std, a.dtype)
    _, cost = nnls(a / std[:, None], residual / std)
    return cost


def refinement_masks(robot, q, qd, known_free, grid, normals, points, probe_m: float = 0.0):
    """(moving_in (P,), unexplored (P,)) bool: the samples that move into the contact,
    ⟨n(x), ẋ(q, q̇)⟩ > 0 (all where qd is None), and those for which the voxel probe_m outward
    along the normal, x + probe_m n(x), is not known free (all where known_free is None)."""
    n = points.shape[0]
    moving_in = jnp.ones(n, bool) if qd is None else \
        dot_last(normals, surface_velocities(robot, q, qd)) > 0
    if known_free is None:
        return moving_in, jnp.ones(n, bool)
    flat = grid.flat_index(grid.world_to_index(points + probe_m * normals))  # grid.size: outside
    free = jnp.concatenate([jnp.reshape(known_free, (-1,)).astype(bool), jnp.zeros(1, bool)])
    return moving_in, ~free[flat]


def candidate_samples(robot, q, qd, known_free, grid, link_weights, normals, points,
                      config: CPFConfig) -> jax.Array:
    """(P,) bool: the surface samples the refinements allow."""
    moving_in, unexplored = refinement_masks(robot, q, qd if config.admissible else None,
                                             known_free if config.unexplored else None, grid,
                                             normals, points, config.unexplored_probe_m)
    return (link_weights[robot.surface_link] > 0) & moving_in & unexplored


def systematic_resample(key, log_w, n: int) -> jax.Array:
    """(n,) indices into log_w (M,) drawn in proportion to exp(log_w), one uniform offset."""
    # An associative scan is slices and adds, the same under vmap (`nnls.dot_last`); a cumsum
    # is not.
    cdf = jax.lax.associative_scan(jnp.add, jnp.exp(log_w - jnp.max(log_w)))
    u = (jnp.arange(n) + jax.random.uniform(key, dtype=cdf.dtype)) / n
    return jnp.minimum(jnp.searchsorted(cdf, u * cdf[-1]), log_w.shape[0] - 1)


def nearest_sample(x, points, blocked) -> jax.Array:
    """(N,) index of the nearest allowed sample to each x (N, 3); blocked (P,) bool."""
    # ‖x − p‖² − ‖x‖² = ‖p‖² − 2x·p: 2.5x faster on CPU than the (N, P, 3) differences.
    offset = jnp.where(blocked, jnp.inf, dot_last(points, points))
    d2 = offset[None, :] - 2.0 * dot_last(x[:, None, :], points[None, :, :])
    return jnp.argmin(d2, axis=-1)


def link_lower_bound(residual, std) -> jax.Array:
    """(7,) a lower bound on ℓ for any point of each link 0..6: link L moves only joints
    1..L, so its Jᵀf is zero on joints L+1..6 and their residual stays unexplained."""
    z = jnp.square(residual / std)
    tail = [jnp.zeros((), z.dtype)]  # tail[-1 - j]: joints j+1..6, built from joint 6 down
    for j in reversed(range(6)):
        tail.append(tail[-1] + z[j])
    return jnp.stack(tail[::-1])


def cluster_estimate(points, link, allowed, sample, log_w, radius: float) -> jax.Array:
    """The estimate's sample index: the weighted centroid of the particles within `radius` of
    the most likely one and on its link, snapped to that link's nearest allowed sample
    (sample (N,) indices, log_w (N,) their log weights)."""
    top = jnp.argmax(log_w)
    top_link = link[sample[top]]
    x = points[sample]
    near = dot_last(x - x[top], x - x[top]) <= radius ** 2
    members = jnp.where(near & (link[sample] == top_link), jnp.exp(log_w - log_w[top]), 0.0)
    total = jax.lax.associative_scan(jnp.add, jnp.concatenate([members[:, None] * x,
                                                               members[:, None]], axis=1))[-1]
    centroid = total[:3] / total[3]
    return nearest_sample(centroid[None], points, ~allowed | (link != top_link))[0]


def heaviest_cluster(points, link, allowed, sample, log_w, radius: float) -> jax.Array:
    """The paper's estimate: the sample index nearest the weighted centroid of the heaviest
    cluster, a cluster being the particles on one link within `radius` of one particle (each
    particle's ball is a candidate; the one of largest total weight wins), snapped to that
    link's nearest allowed sample (sample (N,) indices, log_w (N,) their log weights)."""
    x = points[sample]
    same = link[sample][:, None] == link[sample][None, :]
    diff = x[:, None, :] - x[None, :, :]
    member = same & (dot_last(diff, diff) <= radius ** 2)  # (N, N) j in i's ball
    w = jnp.exp(log_w - jnp.max(log_w))
    mass = jnp.where(member, w[None, :], 0.0)
    top = jnp.argmax(jax.lax.associative_scan(jnp.add, mass, axis=1)[:, -1])  # as dot_last
    members = mass[top]
    total = jax.lax.associative_scan(jnp.add, jnp.concatenate([members[:, None] * x,
                                                               members[:, None]], axis=1))[-1]
    centroid = total[:3] / total[3]
    return nearest_sample(centroid[None], points, ~allowed | (link != link[sample[top]]))[0]


@functools.partial(jax.jit, static_argnames="config")
def filter_estimate(robot, q, residual, key, qd, known_free, grid, link_weights,
                    config: CPFConfig) -> ContactEstimate:
    """The jitted filter on validated input (`particle_filter` checks it); never raises."""
    if residual.ndim == 2:  # rows added one by one, as `nnls.dot_last` (the same under vmap)
        rows = list(residual[-config.residual_samples:])
        residual = functools.reduce(lambda u, v: u + v, rows) / len(rows)
    points, normals = robot_lib.surface_points(robot, q)
    link = robot.surface_link
    allowed = candidate_samples(robot, q, qd, known_free, grid, link_weights, normals, points,
                                config)
    any_allowed = jnp.any(allowed)
    allowed = allowed | ~any_allowed  # keep the arithmetic finite; valid = False below
    log_prior = jnp.where(allowed, jnp.log(link_weights[link]), -jnp.inf)
    n = config.n_particles

    def costs(sample):  # (n,) ℓ and log(exp(−ℓ/2) × prior)
        cost = friction_cone_cost(robot, q, sample, normals, residual, config)
        return cost, -0.5 * cost + log_prior[sample]

    def update(carry, step):  # elite: the most likely particle seen so far, and its log weight
        sample, elite, elite_log_w = carry
        sigma, beta, k = step
        k_resample, k_move = jax.random.split(k)
        cost, log_w = costs(sample)
        top = jnp.argmax(log_w)
        better = log_w[top] > elite_log_w
        elite = jnp.where(better, sample[top], elite)
        elite_log_w = jnp.where(better, log_w[top], elite_log_w)
        tempered = -0.5 * beta * cost + log_prior[sample]
        sample = sample[systematic_resample(k_resample, tempered, n)]
        moved = points[sample] + sigma * jax.random.normal(k_move, (n, 3), points.dtype)
        return (nearest_sample(moved, points, ~allowed), elite, elite_log_w), None

    # The first generation is drawn where the residual allows (module docstring).
    std = jnp.asarray(config.residual_std, points.dtype)
    proposal = log_prior - 0.5 * link_lower_bound(residual, std)[link]
    k_init, k_run = jax.random.split(key)
    # Stratified draws: jax.random.categorical would draw n × P Gumbel numbers (10 ms on CPU).
    sample = systematic_resample(k_init, proposal, n)
    schedule = (jnp.asarray(config.motion_noise(), points.dtype),
                jnp.asarray(config.tempering(), points.dtype),
                jax.random.split(k_run, config.iterations))
    carry = (sample, sample[0], jnp.asarray(-jnp.inf, points.dtype))
    (sample, elite, elite_log_w), _ = jax.lax.scan(update, carry, schedule)

    _, log_w = costs(sample)
    if config.estimate == "cluster":
        best = heaviest_cluster(points, link, allowed, sample, log_w, config.cluster_radius_m)
    else:
        sample = jnp.concatenate([sample, elite[None]])
        log_w = jnp.concatenate([log_w, elite_log_w[None]])
        best = cluster_estimate(points, link, allowed, sample, log_w, config.cluster_radius_m)
    best_link = link[best].astype(jnp.int32)
    return ContactEstimate(point=points[best], link=best_link, normal=normals[best],
                           first_link=best_link, valid=any_allowed & jnp.isfinite(jnp.max(log_w)))


def particle_filter(robot: robot_lib.Robot, q, residual, key, config: CPFConfig = CPFConfig(),
                    qd=None, known_free=None, grid: VoxelGrid | None = None,
                    link_weights=None) -> ContactEstimate:
    """Estimate one contact from the external-torque residual at configuration q.

    q: (6,) joint angles. residual: (6,) or a (T, 6) window (Nm; module docstring says which
    rows are used). key: a PRNG key. qd: (6,) joint velocities (needed by `admissible`).
    known_free: (X, Y, Z) bool voxels known free, on `grid` (needed by `unexplored`).
    link_weights: (7,) non-negative per-link weights, links 0..6 (None = uniform).
    Returns a `ContactEstimate` (point, link, normal, first_link = link, valid). Vmappable
    over q, residual, key, qd, known_free and link_weights; input is checked here (values only
    where concrete), the jitted core never raises.
    """
    if not isinstance(config, CPFConfig):
        raise TypeError(f"config must be a CPFConfig, got {type(config).__name__}")
    q = jnp.asarray(q)
    if q.shape != (6,):
        raise ValueError(f"q must have shape (6,), got {q.shape}")
    if errors.is_concrete(q):
        robot_lib.check_q(robot, q)
    residual = jnp.asarray(residual)
    if residual.ndim not in (1, 2) or residual.shape[-1] != 6 or residual.shape[0] == 0:
        raise ValueError(f"residual must have shape (6,) or (T, 6) with T >= 1, got {residual.shape}")
    errors.check_finite("residual", residual)
    if config.admissible:
        if qd is None:
            raise ValueError("admissible=True needs qd (6,); pass it or set admissible=False")
        qd = jnp.asarray(qd)
        if qd.shape != (6,):
            raise ValueError(f"qd must have shape (6,), got {qd.shape}")
        errors.check_finite("qd", qd)
    else:
        qd = None
    if config.unexplored:
        if known_free is None or grid is None:
            raise ValueError("unexplored=True needs known_free (X, Y, Z) and its grid; pass "
                             "them or set unexplored=False")
        check_grid(grid, known_free, "known_free")
        known_free = jnp.asarray(known_free)
        if known_free.ndim != 3:
            raise ValueError(f"known_free must have shape {grid.shape}, got {known_free.shape}")
    else:
        known_free, grid = None, None
    if link_weights is None:
        link_weights = jnp.ones(N_LINKS, jnp.float32)
    link_weights = jnp.asarray(link_weights, jnp.float32)
    if link_weights.shape != (N_LINKS,):
        raise ValueError(f"link_weights must have shape ({N_LINKS},), got {link_weights.shape}")
    if errors.is_concrete(link_weights):
        lw = errors.as_array("link_weights", link_weights)
        if np.any(lw < 0) or not np.any(lw[1:] > 0):
            raise ValueError(f"link_weights must be >= 0 with a positive one on links 1..6, "
                             f"got {lw.tolist()}")
    return filter_estimate(robot, q, residual, key, qd, known_free, grid, link_weights, config)


def motion_direction(execution: Execution) -> jax.Array:
    """(B, 6) the joint motion that ran into each contact: q_col − q_end (q_end is the stopped
    edge's start after the retract), where it is over 1e-4 rad; else the window's last q̇.

    The window's own q̇ says little: the MJX backend's window ends after the stop, at rest
    (q̇ ~ 0 and noise), and only the sign of ⟨n, J q̇⟩ matters to `admissible`.
    """
    back = execution.q_col - execution.q_end
    far = jnp.sqrt(jnp.sum(jnp.square(back), axis=-1, keepdims=True)) > 1e-4
    return jnp.where(far, back, execution.signals.qd[:, -1])


class CPFLocalizer:
    """`Localizer` over a batch: reads each execution's joint-signal window (B, W, 6).

    q is the window's last sample, the residual its last `residual_samples` rows, q̇ for the
    admissibility test the direction of the motion into the contact (`motion_direction`);
    known free: the voxels known before the execution and those its completed edges certified
    (`execution.free`); with `link_estimator`, the learned estimator reads the window's last
    `window` rows (a shorter window is an error naming both lengths). `valid` is False where
    the execution had no contact. The checkpoint is loaded here: a missing or corrupt one
    fails at construction, naming the file.
    """

    name = "cpf"
    needs_signals = True

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot, config: CPFConfig = CPFConfig()):
        self.grid, self.robot, self.config = grid, robot, config
        self.link_estimator = estimator = load_link_estimator(config)

        def one(q, qd, residual, key, known_free):
            weights = link_prior(estimator, residual, q, config.link_estimator_floor)
            return filter_estimate(robot, q, residual, key, qd if config.admissible else None,
                                   known_free if config.unexplored else None,
                                   grid if config.unexplored else None, weights, config)

        self._localize = jax.jit(jax.vmap(one))

    def __call__(self, execution: Execution, known_free, keys) -> ContactEstimate:
        signals = execution.signals
        check_signals(self.name, signals, self.link_estimator)
        if self.config.unexplored:
            check_grid(self.grid, known_free, "known_free")
            known_free = jnp.asarray(known_free, bool) | jnp.asarray(execution.free, bool)
        else:  # unused: a placeholder with the batch axis
            known_free = jnp.zeros(signals.residual.shape[:1], bool)
        estimate = self._localize(signals.q[:, -1], motion_direction(execution),
                                  signals.residual, keys, known_free)
        return estimate.replace(valid=estimate.valid & execution.contact)


__all__ = ["CPFConfig", "CPFLocalizer", "ESTIMATES", "NO_SIGNALS", "candidate_samples",
           "refinement_masks",
           "cluster_estimate", "filter_estimate", "heaviest_cluster", "motion_direction", "friction_cone_cost", "link_lower_bound", "nearest_sample",
           "particle_filter", "surface_velocities", "systematic_resample"]
