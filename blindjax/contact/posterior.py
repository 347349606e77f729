"""`contact=posterior`: the exhaustive contact posterior, decided for the 4 cm criterion.

The particle filter (`contact.cpf`) searches the same likelihood by sampling; here every
surface sample p of the robot at q is a hypothesis, scored at once (batched exact NNLS, the
filter's friction-cone QP ℓ(p) = min_{α ≥ 0} ‖Σ^{-1/2}(JₚᵀVα − r)‖²):

    w(p) ∝ exp(−ℓ(p)/2) · prior(link(p)) · a(p) · u(p),

and the estimate is the sample x that holds the most posterior mass within radius_m,
argmax_x Σ_p w(p) [‖p − x‖ ≤ radius_m]: the Bayes decision for "within radius_m of the truth"
(the argmax of w alone is that decision for radius 0). Candidates x are the top_k samples by w.

The noise model Σ = diag(residual_std²) is fitted, not assumed: the observer's residual in
free motion holds the model-error bias and filtered sensor noise, and its per-joint RMS
(`synthetic.residual_std` of `synthetic.free_motion_windows`, 20 000 windows) is the default
below; the sensor noise alone (0.5 / 0.13 Nm) is 3–20× too small and makes the likelihood
overconfident in the wrong basin.

The refinements are soft weights rather than exclusions, so that they compose (each only
reweights what the others left): a(p) = 1 where the sample moves into the contact
(⟨n, J q̇⟩ > 0), else admissible_weight; u(p) = 1 where the sample's voxel is not known free,
else unexplored_weight, read `unexplored_probe_m` outward along the normal as the filter does
(`cpf.refinement_masks`: the voxel of a true contact on the robot's surface is often one the
motion certified free a moment before, the obstacle's side of it never);
prior(link) = floor + (1 − floor) p_link from the learned link estimator, or 1.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

import blindjax.robot as robot_lib
from blindjax import errors
from blindjax.contact import refinements
from blindjax.contact.cpf import friction_cone_cost, motion_direction, refinement_masks
from blindjax.contact.nnls import MAX_RAYS
from blindjax.contact.refinements import (
    UNEXPLORED_PROBE_M,
    check_signals,
    link_prior,
    load_link_estimator,
)
from blindjax.contracts import ContactEstimate, Execution
from blindjax.world.grid import VoxelGrid, check_grid

FITTED_RESIDUAL_STD = (1.0786, 1.3033, 0.5856, 0.2051, 0.1388, 0.1030)
"""Per-joint RMS (Nm) of the observer's free-motion residual under the MJX backend's default
model error (`synthetic.residual_std(synthetic.free_motion_windows(20000, 0))`; a test refits it)."""


@dataclasses.dataclass(frozen=True)
class PosteriorConfig:
    """mu, n_rays: the friction cone (as the filter's). residual_std: (6,) Σ's per-joint std
    (Nm; fitted, module docstring). residual_samples: a (T, 6) window is reduced to the mean of
    its last this-many rows. radius_m: the decision radius. top_k: candidates for the decision.
    admissible, unexplored, link_estimator: the refinements, and admissible_weight,
    unexplored_weight: the weight of a sample each one disfavours (0 = excluded).
    link_estimator_checkpoint ("" = the shipped one), link_estimator_floor: as the filter's."""

    mu: float = 0.4
    n_rays: int = 4
    residual_std: tuple[float, ...] = FITTED_RESIDUAL_STD
    residual_samples: int = 1
    radius_m: float = 0.04
    top_k: int = 64
    admissible: bool = True
    admissible_weight: float = 0.05
    unexplored: bool = True
    unexplored_weight: float = 0.2
    unexplored_probe_m: float = UNEXPLORED_PROBE_M
    link_estimator: bool = False
    link_estimator_checkpoint: str = ""
    link_estimator_floor: float = 0.1

    def __post_init__(self):
        need = functools.partial(errors.require, self)
        refinements.check_settings(self, MAX_RAYS)
        need(errors.is_real(self.radius_m, 0.0), "radius_m", ">= 0 (m)")
        need(errors.is_int(self.top_k, 1), "top_k", "an int >= 1")
        for name in ("admissible_weight", "unexplored_weight"):
            need(errors.is_real(getattr(self, name), 0.0, 1.0), name, "in [0, 1]")


def log_posterior(robot, q, qd, residual, known_free, grid, link_weights,
                  config: PosteriorConfig):
    """(P,) log w(p) of every surface sample (module docstring; −inf where excluded), with the
    samples' points and normals (P, 3) at q. residual: (6,)."""
    points, normals = robot_lib.surface_points(robot, q)
    n = points.shape[0]
    cost = friction_cone_cost(robot, q, jnp.arange(n), normals, residual, config)
    log_w = -0.5 * cost + jnp.log(link_weights[robot.surface_link])
    moving_in, unexplored = refinement_masks(robot, q, qd, known_free, grid, normals, points,
                                             config.unexplored_probe_m)
    if config.admissible:
        log_w += jnp.where(moving_in, 0.0, jnp.log(config.admissible_weight))
    if config.unexplored:
        log_w += jnp.where(unexplored, 0.0, jnp.log(config.unexplored_weight))
    return log_w, points, normals


def decide(log_w, points, radius_m: float, top_k: int) -> jax.Array:
    """The sample index holding the most posterior mass within radius_m (of the top_k by w)."""
    k = min(top_k, log_w.shape[0])
    _, cand = jax.lax.top_k(log_w, k)
    w = jnp.exp(log_w - jnp.max(log_w))
    d2 = jnp.sum(jnp.square(points[cand][:, None, :] - points[None, :, :]), axis=-1)  # (k, P)
    mass = jnp.sum(jnp.where(d2 <= radius_m * radius_m, w[None, :], 0.0), axis=-1)
    return cand[jnp.argmax(mass)]


def estimate_one(robot, q, qd, residual, known_free, grid, link_weights,
                 config: PosteriorConfig) -> ContactEstimate:
    """One contact's estimate (pure; vmap it). residual: (6,) or (T, 6)."""
    if residual.ndim == 2:
        residual = jnp.mean(residual[-config.residual_samples:], axis=0)
    log_w, points, normals = log_posterior(robot, q, qd, residual, known_free, grid,
                                           link_weights, config)
    best = decide(log_w, points, config.radius_m, config.top_k)
    link = robot.surface_link[best].astype(jnp.int32)
    return ContactEstimate(point=points[best], link=link, normal=normals[best], first_link=link,
                           valid=jnp.isfinite(log_w[best]))


class PosteriorLocalizer:
    """`Localizer` over a batch, read like `CPFLocalizer`: q the window's last sample, the
    residual its last `residual_samples` rows, the motion into the contact from the execution
    (`cpf.motion_direction`), known free the voxels known before it and those its completed
    edges certified. `valid` is False where the execution had no contact."""

    name = "posterior"
    needs_signals = True

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot,
                 config: PosteriorConfig = PosteriorConfig()):
        self.grid, self.robot, self.config = grid, robot, config
        self.link_estimator = estimator = load_link_estimator(config)

        def one(q, qd, residual, known_free):
            weights = link_prior(estimator, residual, q, config.link_estimator_floor)
            return estimate_one(robot, q, qd, residual, known_free, grid, weights, config)

        self._localize = jax.jit(jax.vmap(one))

    def __call__(self, execution: Execution, known_free, keys) -> ContactEstimate:
        del keys  # deterministic
        signals = execution.signals
        check_signals(self.name, signals, self.link_estimator)
        check_grid(self.grid, known_free, "known_free")
        known = jnp.asarray(known_free, bool) | jnp.asarray(execution.free, bool)
        est = self._localize(signals.q[:, -1], motion_direction(execution), signals.residual,
                             known)
        return est.replace(valid=est.valid & execution.contact)


__all__ = ["FITTED_RESIDUAL_STD", "PosteriorConfig", "PosteriorLocalizer", "decide",
           "estimate_one", "log_posterior"]
