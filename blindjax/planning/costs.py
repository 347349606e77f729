"""The planners' shared edge cost: what every planner pays, and the seam each planner fills.

c(e) = c_dist * (1 + p_planner(e) + w * c_W(e)), infinite when e hits known occupancy or its
planner rules it out. c_dist is the joint-space length; p_planner is the planner's own
penalty (CHS's hypothesis term, CMAX's discrepancy term); c_W(e) is the largest occupancy level
exceeded by a voxel of S(e) (max Ŵ over the swept volume, quantized to OCCUPANCY_LEVELS), with
a weight w and an optional pruning threshold that the planner chooses (`LatticePlanner.occupancy`).
Penalties are per unit of joint-space distance so that the lattice resolution does not change
their meaning; every cost is >= c_dist, which keeps the joint-distance heuristic admissible.

A planner is a `LatticePlanner`: its settings (a `CostConfig` subclass), its edge terms, how it
reads the occupancy estimate, and how it folds an observed contact into the `CostData` it plans
with. The planners are `chs`, `cmax`, `wunknown` and `freespace` (one module each), registered
in `blindjax.stages`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

import blindjax.robot as robot_lib
from blindjax.errors import config_error
from blindjax.world import VoxelGrid, spheres_hit, spheres_hit_fields, swept_margin

# Ŵ levels: c_W(e) is the largest level exceeded by some voxel of S(e) (max occupancy over S(e),
# quantized), computed with one distance field per level.
OCCUPANCY_LEVELS = (0.1, 0.3, 0.5, 0.7, 0.8, 0.9)


@dataclasses.dataclass(frozen=True)
class CostConfig:
    """The settings every planner's edge cost shares (each planner's settings extend it).

    n_samples: samples per edge for its collision tests against the known occupancy and Ŵ.
    """

    n_samples: int = 4

    def __post_init__(self):
        if self.n_samples < 1:
            raise config_error("n_samples", self.n_samples, ">= 1")


def check_nonnegative(config, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not (value >= 0 and math.isfinite(value)):
            raise config_error(name, value, "finite and >= 0")


def check_level(config, name: str) -> None:
    if getattr(config, name) not in OCCUPANCY_LEVELS:
        raise config_error(name, getattr(config, name),
                           f"one of the occupancy levels {OCCUPANCY_LEVELS}")


@struct.dataclass(frozen=True)
class CostData:
    """Per-scene inputs of the edge cost (add a leading batch axis to vmap over scenes).

    known_dist: (X, Y, Z) distance field of the known occupancy (cabinet walls).
    level_dist: (X, Y, Z, L) distance fields of {Ŵ > level_l} for OCCUPANCY_LEVELS, channels
      last (one lookup reads every level of a voxel).
    kappa_idx: (H, K, 3) int32 CHS voxels; kappa_valid: (H, K) bool; kappa_exact: (H,) bool
      (False when a set was subsampled to K voxels: it then never drives P to 0).
    invalid_z: (E, D) int32 lattice vertices (absolute: z of the trial's first lattice) of
      attempted and invalidated edges with invalid_action (E,) int32, invalid_valid (E,) bool.
    z_offset: (D,) int32 absolute z of the current search lattice's vertex 0.
    flat_idx (P, 3) int32, flat_set (P,) int32: the valid voxels of all sets as one list with
      each voxel's set (-1: an empty slot), made by chs.pack_sets so that the CHS count does not
      test padding; None: the (H, K) slots are flattened as they are.
    """

    known_dist: jax.Array
    level_dist: jax.Array
    kappa_idx: jax.Array
    kappa_valid: jax.Array
    kappa_exact: jax.Array
    invalid_z: jax.Array
    invalid_action: jax.Array
    invalid_valid: jax.Array
    z_offset: jax.Array
    flat_idx: jax.Array | None = None
    flat_set: jax.Array | None = None


@struct.dataclass(frozen=True)
class EdgeBatch:
    """M edges being costed, as a planner's `edge_terms` sees them.

    data: the scene's CostData. q_from, q_to (M, D). z_abs (M, D) int32 absolute lattice vertex
    of each edge's start; action (M,) int32. spheres (M, T, S, 4): the robot's spheres at the
    edge's T = n_samples samples (t = 1/T .. 1). c_dist (M,) joint-space length.
    """

    data: CostData
    q_from: jax.Array
    q_to: jax.Array
    z_abs: jax.Array
    action: jax.Array
    spheres: jax.Array
    c_dist: jax.Array


@struct.dataclass(frozen=True)
class ContactRecord:
    """One scene's execution as a planner folds it in (`LatticePlanner.fold_contact`).

    observed: bool, a contact stopped this execution (of an active scene). z_abs (D,) int32:
    the stopped edge's start (absolute lattice vertex); action: int32 its action. q_col (D,):
    where the contact was detected. first_link: int32 the most proximal link believed in
    contact. region (X, Y, Z) bool: where an obstacle can be (unknown and not known free).
    kappa_slot, invalid_slot: int32 the next hypothesis and invalid-edge slots. key: PRNG key.
    """

    observed: jax.Array
    z_abs: jax.Array
    action: jax.Array
    q_col: jax.Array
    first_link: jax.Array
    region: jax.Array
    kappa_slot: jax.Array
    invalid_slot: jax.Array
    key: jax.Array


@dataclasses.dataclass(frozen=True)
class OccupancyUse:
    """How a planner reads Ŵ: weight of c_W, and the level above which a voxel prunes an edge
    (None: never prunes)."""

    weight: float
    prune_above: float | None = None


class LatticePlanner:
    """A planner of the lattice Weighted A*: built from (grid, robot, config) like every stage.

    Subclasses set `name`, take their settings dataclass, and override what differs:
    `edge_terms` (their penalty and infeasibility), `occupancy` (how Ŵ enters the cost),
    `fold_contact` (what an observed contact adds to CostData) and `adds_hypotheses` (whether
    fold_contact fills a hypothesis slot: the loop counts them).
    """

    name = ""
    adds_hypotheses = False

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot, config: CostConfig):
        self.grid, self.robot, self.config = grid, robot, config

    def occupancy(self, with_predictor: bool) -> OccupancyUse | None:
        """How the edge cost reads Ŵ (None: not at all). with_predictor: an informative
        (learned) predictor supplies it."""
        return None

    def uses_occupancy(self, with_predictor: bool) -> bool:
        """Does the edge cost read the occupancy estimate (c_W, or pruning on it)?"""
        return self.occupancy(with_predictor) is not None

    def edge_terms(self, batch: EdgeBatch, resolution) -> tuple[jax.Array, jax.Array]:
        """(penalty (M,), infeasible (M,) bool) of this planner's own model."""
        return jnp.zeros_like(batch.c_dist), jnp.zeros(batch.c_dist.shape, bool)

    def check_resolution(self, resolution) -> None:
        """Raise ValueError if the edge cost cannot be built without `resolution` (None)."""

    def fold_contact(self, data: CostData, record: ContactRecord) -> CostData:
        """CostData after one scene's execution (pure; the loop vmaps it)."""
        return data

    def make_edge_cost(self, with_predictor: bool = False, resolution=None):
        """`edge_cost(data, q_from (M,D), q_to (M,D), z_from (M,D), action (M,)) -> (M,)`.

        with_predictor: an informative predictor supplies the occupancy estimate
        (`occupancy`). resolution: (D,) the lattice's steps (rad), for planners that measure
        joint-space distances in radians (CMAX).
        """
        self.check_resolution(resolution)
        grid, robot = self.grid, self.robot
        n = self.config.n_samples
        t = jnp.arange(1, n + 1, dtype=jnp.float32) / n
        margin = swept_margin(grid)
        use = self.occupancy(with_predictor)
        levels = jnp.asarray(OCCUPANCY_LEVELS, jnp.float32)
        prune = None if use is None or use.prune_above is None else OCCUPANCY_LEVELS.index(
            use.prune_above)

        def edge_cost(data: CostData, q_from, q_to, z_from, action):
            c_dist = jnp.linalg.norm(q_to - q_from, axis=-1)
            q = (1.0 - t[:, None]) * q_from[:, None, :] + t[:, None] * q_to[:, None, :]
            spheres = robot_lib.link_spheres(robot, q)  # (M, T, S, 4)
            flat = spheres.reshape(spheres.shape[0], -1, 4)
            infeasible = jnp.any(spheres_hit(grid, data.known_dist, flat, margin), axis=-1)
            batch = EdgeBatch(data=data, q_from=q_from, q_to=q_to, z_abs=z_from + data.z_offset,
                              action=action, spheres=spheres, c_dist=c_dist)
            penalty, ruled_out = self.edge_terms(batch, resolution)
            infeasible |= ruled_out
            if use is not None:
                hits = jnp.any(spheres_hit_fields(grid, data.level_dist, flat, margin), axis=-2)
                c_w = jnp.max(jnp.where(hits, levels, 0.0), axis=-1)
                penalty += use.weight * c_w
                if prune is not None:
                    infeasible |= hits[:, prune]
            cost = c_dist * (1.0 + penalty)
            return jnp.where(infeasible, jnp.inf, cost)

        return edge_cost


def attempted(batch: EdgeBatch) -> jax.Array:
    """(M,) bool: the edge is an attempted and invalidated (vertex, action) pair."""
    data = batch.data
    same = (jnp.all(batch.z_abs[:, None, :] == data.invalid_z[None], axis=-1)
            & (batch.action[:, None] == data.invalid_action[None]) & data.invalid_valid[None])
    return jnp.any(same, axis=-1)


def add_invalid_edge(data: CostData, slot, z_abs, action) -> CostData:
    """Record an attempted and invalidated (vertex, action) pair."""
    return data.replace(
        invalid_z=data.invalid_z.at[slot].set(z_abs.astype(jnp.int32)),
        invalid_action=data.invalid_action.at[slot].set(jnp.int32(action)),
        invalid_valid=data.invalid_valid.at[slot].set(True),
    )


def flatten_sets(kappa_idx, kappa_valid, size: int | None = None):
    """(..., H, K, 3), (..., H, K) -> flat_idx (..., P, 3), flat_set (..., P): the valid voxels
    first (in set order), each with its set's index, -1 for the empty slots; P = size or H*K."""
    h, k = kappa_valid.shape[-2:]
    lead = kappa_valid.shape[:-2]
    valid = kappa_valid.reshape(lead + (h * k,))
    sets = jnp.broadcast_to(jnp.repeat(jnp.arange(h, dtype=jnp.int32), k), valid.shape)
    order = jnp.argsort(~valid, axis=-1, stable=True)[..., :h * k if size is None else size]
    idx = jnp.take_along_axis(kappa_idx.reshape(lead + (h * k, 3)), order[..., None], axis=-2)
    return idx, jnp.where(jnp.take_along_axis(valid, order, -1),
                          jnp.take_along_axis(sets, order, -1), -1)


def subtract_free(data: CostData, free) -> CostData:
    """κ_i <- κ_i minus known-free voxels, for every hypothesis."""
    i = data.kappa_idx
    is_free = free[i[..., 0], i[..., 1], i[..., 2]]
    return data.replace(kappa_valid=data.kappa_valid & ~is_free)


def pack_sets(data: CostData, n_sets: int | None = None) -> CostData:
    """Each set's valid voxels moved to the front and all sets' voxels listed in
    `flat_idx`/`flat_set` (the valid ones first), for `chs.kappa_counts`. n_sets: keep only the
    first n_sets slots (None: all of them, the loop's choice: the shapes, and so the compiled
    plan, then stay the same from the first plan of a trial to its last). Counts are unchanged:
    empty slots count nothing.
    """
    n_sets = data.kappa_valid.shape[-2] if n_sets is None else n_sets
    valid = data.kappa_valid[..., :n_sets, :]
    order = jnp.argsort(~valid, axis=-1, stable=True)
    idx = jnp.take_along_axis(data.kappa_idx[..., :n_sets, :, :], order[..., None], axis=-2)
    valid = jnp.take_along_axis(valid, order, axis=-1)
    flat_idx, flat_set = flatten_sets(idx, valid)
    return data.replace(kappa_idx=idx, kappa_valid=valid, kappa_exact=data.kappa_exact[..., :n_sets],
                        flat_idx=flat_idx, flat_set=flat_set)


def make_heuristic(resolution):
    """h(z) = sum_j |z_j - z_goal_j| * res_j: the lattice's unobstructed shortest path (each
    action moves one joint by one step at cost res_j), so admissible and consistent whenever
    every edge costs >= c_dist. The goal is absolute z = 0, i.e. -z_offset in the search lattice.
    """
    res = jnp.asarray(resolution, jnp.float32)

    def heuristic(data: CostData, q, z):
        return jnp.sum(jnp.abs(z + data.z_offset).astype(jnp.float32) * res, axis=-1)

    return heuristic


def empty_cost_data(grid: VoxelGrid, n_kappa: int, kappa_capacity: int, n_invalid: int,
                    dim: int = 6) -> CostData:
    """CostData with no hypotheses, no invalidated edges and nothing known but free space."""
    far = jnp.full(grid.shape, 1e3, jnp.float32)
    return CostData(
        known_dist=far,
        level_dist=jnp.broadcast_to(far[..., None], grid.shape + (len(OCCUPANCY_LEVELS),)),
        kappa_idx=jnp.zeros((n_kappa, kappa_capacity, 3), jnp.int32),
        kappa_valid=jnp.zeros((n_kappa, kappa_capacity), bool),
        kappa_exact=jnp.ones((n_kappa,), bool),
        invalid_z=jnp.zeros((n_invalid, dim), jnp.int32),
        invalid_action=jnp.zeros((n_invalid,), jnp.int32),
        invalid_valid=jnp.zeros((n_invalid,), bool),
        z_offset=jnp.zeros((dim,), jnp.int32),
    )


def level_distance_fields(grid: VoxelGrid, occupancy_estimate, distance_fn) -> jax.Array:
    """(X, Y, Z, L) distance fields of {Ŵ > level} for each OCCUPANCY_LEVELS entry."""
    masks = occupancy_estimate[None] > jnp.asarray(OCCUPANCY_LEVELS)[:, None, None, None]
    return jnp.moveaxis(jax.vmap(lambda m: distance_fn(grid, m))(masks), 0, -1)


__all__ = [
    "OCCUPANCY_LEVELS", "ContactRecord", "CostConfig", "CostData", "EdgeBatch", "LatticePlanner",
    "OccupancyUse", "add_invalid_edge", "attempted", "check_level", "check_nonnegative",
    "empty_cost_data", "flatten_sets", "level_distance_fields", "make_heuristic", "pack_sets",
    "subtract_free",
]
