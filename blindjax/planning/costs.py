"""Edge cost models of the paper: CHS, CMAX and the occupancy-map (Ŵ_unknown) penalty.

c(e) = c_dist * (1 + alpha * c_CHS + cmax_penalty * c_CMAX + beta * c_W), infinite when e hits
known occupancy, was attempted and invalidated (CHS, CMAX), has CHS validity 0, or (Ŵ only)
meets a voxel with estimated occupancy above the threshold. Penalties are per unit of
joint-space distance so that the lattice resolution does not change their meaning; every cost is
>= c_dist, which keeps the joint-distance heuristic admissible.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

import blindjax.robot as robot_lib
from blindjax.errors import config_error
from blindjax.world import VoxelGrid, lever_arms, spheres_hit, spheres_hit_fields, swept_margin

PLANNERS = ("chs", "cmax", "wunknown")
CMAX_METRICS = ("euclidean", "lever", "cells")
CMAX_COSTS = ("inverse", "flat")
# Ŵ levels: c_W(e) is the largest level exceeded by some voxel of S(e) (max occupancy over S(e),
# quantized), computed with one distance field per level.
OCCUPANCY_LEVELS = (0.1, 0.3, 0.5, 0.7, 0.8, 0.9)


@dataclasses.dataclass(frozen=True)
class CostConfig:
    """The cost model of a planner variant (`planner=` in conf/; one home for each default).

    planner: 'chs' | 'cmax' | 'wunknown'.
    alpha: CHS weight, c_CHS = alpha (1/P - 1); 10 as UM-ARM-Lab's CHS (alpha >> beta, as in
      the paper).
    beta: occupancy-penalty weight of c_W, bounded, so it only biases the search. Vanilla CHS
      and CMAX do not look at the occupancy estimate (paper, Results): for them beta applies
      only with an informative (learned) predictor; Ŵ_unknown always uses it
      (`uses_occupancy`).
    cmax_delta: CMAX's neighbourhood of a discrepancy, in radians of joint-space distance
      (`cmax_metric`). The CMAX authors' δ = 3 cells of a tenth of each joint's range is about
      0.5-0.85 rad on the shoulder and elbow; 3 cells of our fine lattice would be 0.06 rad.
    cmax_metric: the joint-space distance d: `euclidean` (||Δq||, rad), `lever` (each joint
      weighted by its lever arm over the largest one: rad at the longest arm), or `cells`
      (lattice cells, the reference code's unit; cmax_delta is then in cells).
    cmax_cost: `inverse` (the paper: cmax_penalty · s / d, s the finest lattice step in the
      metric's unit, so one step away costs cmax_penalty per unit distance) or `flat` (the
      CMAX code's inflated cost: cmax_penalty anywhere within δ).
    cmax_penalty: CMAX inflated cost per unit distance (CMAX++ uses 100; 1e6 swamps float32).
    occupied_threshold: Ŵ prunes edges through voxels above it (paper: 0.8).
    n_samples: samples per edge for collision tests; count_samples: the samples (a subset: the
      last `count_samples` of them) on which |S(e) ∩ κ| is counted, and count_near: how many of
      those sphere samples (the nearest to any κ's box) are tested — both give a lower bound of
      the full count, so CHS never prunes on it falsely.
    """

    planner: str = "chs"
    alpha: float = 10.0
    beta: float = 1.0
    cmax_delta: float = 0.3
    cmax_metric: str = "euclidean"
    cmax_cost: str = "inverse"
    cmax_penalty: float = 100.0
    occupied_threshold: float = 0.8
    n_samples: int = 4
    count_samples: int = 2
    count_near: int = 16

    def __post_init__(self):
        if self.planner not in PLANNERS:
            raise config_error("planner", self.planner, f"one of {', '.join(PLANNERS)}")
        for name in ("alpha", "beta", "cmax_delta", "cmax_penalty"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise config_error(name, value, "finite and >= 0")
        if self.cmax_metric not in CMAX_METRICS:
            raise config_error("cmax_metric", self.cmax_metric, f"one of {', '.join(CMAX_METRICS)}")
        if self.cmax_cost not in CMAX_COSTS:
            raise config_error("cmax_cost", self.cmax_cost, f"one of {', '.join(CMAX_COSTS)}")
        if self.occupied_threshold not in OCCUPANCY_LEVELS:
            raise config_error("occupied_threshold", self.occupied_threshold,
                               f"one of the occupancy levels {OCCUPANCY_LEVELS}")
        if self.n_samples < 1:
            raise config_error("n_samples", self.n_samples, ">= 1")
        if not 1 <= self.count_samples <= self.n_samples:
            raise config_error("count_samples", self.count_samples,
                               f"in [1, n_samples={self.n_samples}]")
        if self.count_near < 1:
            raise config_error("count_near", self.count_near, ">= 1")

    def uses_occupancy(self, with_predictor: bool) -> bool:
        """Does the edge cost read the occupancy estimate (c_W, and Ŵ's pruning)?"""
        return self.planner == "wunknown" or (with_predictor and self.beta > 0)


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


def chs_validity(counts, sizes, exact):
    """P(v(e) = 1 | κ) = Π_i (1 - |S(e) ∩ κ_i| / |κ_i|) over (..., H); empty sets are ignored.

    A subsampled set (exact False) is capped below 1 so that it never proves invalidity alone.
    """
    sizes = jnp.asarray(sizes, jnp.float32)
    frac = jnp.where(sizes > 0, counts / jnp.maximum(sizes, 1.0), 0.0)
    frac = jnp.where(exact, frac, jnp.minimum(frac, 1.0 - 1.0 / jnp.maximum(sizes + 1.0, 2.0)))
    return jnp.prod(1.0 - frac, axis=-1)


def cmax_penalty(z_from, action, invalid_z, invalid_action, invalid_valid, delta, scale=None,
                 flat: bool = False):
    """max over same-action discrepancies within delta of 1/d (inf at d = 0), or 1 (flat);
    (M,). d = ||(z_from - z_invalid) * scale|| (scale (D,): the metric's unit per lattice cell;
    None = cells); the inverse penalty is normalized to min(scale) / d."""
    dz = (z_from[:, None, :] - invalid_z[None]).astype(jnp.float32)
    unit = 1.0
    if scale is not None:
        scale = jnp.asarray(scale, jnp.float32)
        dz, unit = dz * scale, jnp.min(scale)
    d = jnp.linalg.norm(dz, axis=-1)
    near = invalid_valid[None] & (invalid_action[None] == action[:, None]) & (d < delta)
    inv_d = jnp.where(d > 0, unit / jnp.maximum(d, 1e-9), jnp.inf)
    if flat:
        inv_d = jnp.where(d > 0, 1.0, jnp.inf)
    return jnp.max(jnp.where(near, inv_d, 0.0), axis=-1, initial=0.0)


def cmax_scale(robot: robot_lib.Robot, resolution, metric: str):
    """(D,) the CMAX metric's unit per lattice cell of each joint (None for `cells`)."""
    if metric == "cells":
        return None
    res = np.asarray(resolution, np.float64)
    if metric == "lever":
        arm = lever_arms(robot).max(axis=1)
        res = res * arm / arm.max()
    return res


def kappa_counts(grid: VoxelGrid, spheres, margin: float, kappa_idx, kappa_valid, n_near: int,
                 flat_idx=None, flat_set=None):
    """|κ_h ∩ voxels(spheres)| for each edge and hypothesis: (M, H) int32.

    spheres: (M, N, 4) sphere samples of each edge; kappa_idx (H, K, 3), kappa_valid (H, K);
    flat_idx, flat_set: the same voxels as one list (`flatten_sets`; made here when None).
    Each edge keeps the n_near samples closest to any set's bounding box (one selection shared by
    all sets) and tests them against every listed voxel (the world module's voxelization rule,
    exactly); a one-hot product sums the hits per set. When more than n_near samples reach some
    box the result is a lower bound of the count, so P(valid) is never under-estimated to 0.
    """
    if flat_idx is None:
        flat_idx, flat_set = flatten_sets(kappa_idx, kappa_valid)
    c, r = spheres[..., :3], spheres[..., 3]
    g = grid.world_to_index(c)
    reach = (r + jnp.linalg.norm(c - grid.index_to_world(g), axis=-1) + margin) / grid.voxel_size
    reach2 = reach * reach
    big = jnp.int32(1 << 20)
    lo = jnp.min(jnp.where(kappa_valid[..., None], kappa_idx, big), axis=1)  # (H, 3)
    hi = jnp.max(jnp.where(kappa_valid[..., None], kappa_idx, -big), axis=1)
    score = jnp.full(reach.shape, jnp.inf)  # squared gap to the nearest box minus reach^2
    for h in range(kappa_idx.shape[0]):
        gap = jnp.maximum(jnp.maximum(lo[h] - g, g - hi[h]), 0)
        score = jnp.minimum(score, jnp.sum(gap * gap, axis=-1).astype(jnp.float32) - reach2)
    neg, sel = jax.lax.top_k(-score, min(n_near, spheres.shape[-2]))
    gs = jnp.take_along_axis(g, sel[..., None], axis=-2)  # (M, n, 3)
    rs = jnp.where(-neg <= 0.0, jnp.take_along_axis(reach2, sel, axis=-1), -1.0)
    # One sample at a time in exact int32 arithmetic: the (M, P) test fuses, where a
    # (M, P, n, 3) difference array would be built in memory (7x slower on a CPU).
    inside = jnp.zeros((g.shape[0], flat_idx.shape[0]), bool)
    for k in range(sel.shape[-1]):
        d = flat_idx[None] - gs[:, None, k, :]
        inside |= jnp.sum(d * d, axis=-1).astype(jnp.float32) <= rs[:, None, k]
    inside &= (flat_set >= 0) & grid.contains(flat_idx)
    member = flat_set[:, None] == jnp.arange(kappa_idx.shape[0])  # (P, H)
    counts = jnp.dot(inside.astype(jnp.float32), member.astype(jnp.float32),
                     precision=jax.lax.Precision.HIGHEST)  # sums of 0/1: exact in float32
    return counts.astype(jnp.int32)


def make_edge_cost(grid: VoxelGrid, robot: robot_lib.Robot, config: CostConfig,
                   with_predictor: bool = False, resolution=None):
    """`edge_cost(data, q_from (M,D), q_to (M,D), z_from (M,D), action (M,)) -> (M,)`.

    with_predictor: an informative predictor supplies the occupancy estimate, so beta applies
    to CHS and CMAX too (`CostConfig.uses_occupancy`). resolution: (D,) the lattice's steps
    (rad), which CMAX's metric needs unless it counts cells.
    """
    if config.planner == "cmax" and config.cmax_metric != "cells" and resolution is None:
        raise ValueError(f"CMAX with cmax_metric={config.cmax_metric!r} needs the lattice "
                         "resolution: make_edge_cost(..., resolution=...)")
    scale = cmax_scale(robot, resolution, config.cmax_metric) if config.planner == "cmax" else None
    n, n_count = config.n_samples, config.count_samples
    t = jnp.arange(1, n + 1, dtype=jnp.float32) / n
    margin = swept_margin(grid)
    prune_level = OCCUPANCY_LEVELS.index(config.occupied_threshold)
    levels = jnp.asarray(OCCUPANCY_LEVELS, jnp.float32)

    def edge_cost(data: CostData, q_from, q_to, z_from, action):
        c_dist = jnp.linalg.norm(q_to - q_from, axis=-1)
        q = (1.0 - t[:, None]) * q_from[:, None, :] + t[:, None] * q_to[:, None, :]
        spheres = robot_lib.link_spheres(robot, q)  # (M, T, S, 4)
        flat = spheres.reshape(spheres.shape[0], -1, 4)
        infeasible = jnp.any(spheres_hit(grid, data.known_dist, flat, margin), axis=-1)
        penalty = jnp.zeros_like(c_dist)
        z_abs = z_from + data.z_offset
        if config.planner in ("chs", "cmax"):
            same = (jnp.all(z_abs[:, None, :] == data.invalid_z[None], axis=-1)
                    & (action[:, None] == data.invalid_action[None]) & data.invalid_valid[None])
            infeasible |= jnp.any(same, axis=-1)
        if config.planner == "chs":
            tail = spheres[:, n - n_count:].reshape(spheres.shape[0], -1, 4)
            count = kappa_counts(grid, tail, margin, data.kappa_idx, data.kappa_valid,
                                 config.count_near, data.flat_idx, data.flat_set)
            sizes = jnp.sum(data.kappa_valid, axis=-1)
            p_valid = chs_validity(count, sizes, data.kappa_exact)
            infeasible |= p_valid <= 0.0
            penalty += config.alpha * (1.0 / jnp.maximum(p_valid, 1e-12) - 1.0)
        if config.planner == "cmax":
            pen = cmax_penalty(z_abs, action, data.invalid_z, data.invalid_action,
                               data.invalid_valid, config.cmax_delta, scale,
                               config.cmax_cost == "flat")
            penalty += config.cmax_penalty * jnp.where(jnp.isinf(pen), 0.0, pen)
        if config.uses_occupancy(with_predictor):
            hits = jnp.any(spheres_hit_fields(grid, data.level_dist, flat, margin), axis=-2)
            c_w = jnp.max(jnp.where(hits, levels, 0.0), axis=-1)
            penalty += config.beta * c_w
            if config.planner == "wunknown":
                infeasible |= hits[:, prune_level]
        cost = c_dist * (1.0 + penalty)
        return jnp.where(infeasible, jnp.inf, cost)

    return edge_cost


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
    "PLANNERS", "OCCUPANCY_LEVELS", "CMAX_METRICS", "CMAX_COSTS", "CostConfig", "CostData",
    "chs_validity", "cmax_penalty", "cmax_scale",
    "kappa_counts", "flatten_sets",
    "make_edge_cost", "make_heuristic", "empty_cost_data", "level_distance_fields",
]
