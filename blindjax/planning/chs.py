"""CHS: Collision Hypothesis Sets (Saund et al.; the paper's Eq. 5), the paper's main planner.

A contact at q_col whose most proximal link in contact is k adds κ = the voxels of links k..6 at
q_col (the voxelization rule with the swept margin, so κ holds every voxel that could have
triggered the detection), restricted to the unknown region, minus known-free. At least one voxel
of κ is occupied. Every free sweep is subtracted from every κ (`costs.subtract_free`). A κ
larger than the capacity K is kept as a uniform random subsample and marked inexact (it then
biases costs but never prunes).

c_CHS(e) = alpha (1/P(valid | κ) - 1), P = Π_i (1 - |S(e) ∩ κ_i| / |κ_i|); P = 0 prunes, and so
does the attempted-and-invalidated edge itself. With a (learned) predictor, beta c_W biases the
cost too; vanilla CHS does not read the map (paper, Results).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

import blindjax.robot as robot_lib
from blindjax.errors import config_error
from blindjax.planning.costs import (
    ContactRecord,
    CostConfig,
    CostData,
    EdgeBatch,
    LatticePlanner,
    OccupancyUse,
    add_invalid_edge,
    attempted,
    check_nonnegative,
    flatten_sets,
)
from blindjax.world import VoxelGrid, link_voxels, swept_margin


@dataclasses.dataclass(frozen=True)
class CHSConfig(CostConfig):
    """alpha: CHS weight, c_CHS = alpha (1/P - 1); 10 as UM-ARM-Lab's CHS (alpha >> beta, as in
      the paper). beta: weight of c_W, only with an informative (learned) predictor; 3 was
      chosen with the shipped CNN on the 24 calibration scenes a domain (iterations cut 1.20x /
      1.34x against beta 1's 1.13x / 1.19x) and held on 24 fresh ones (1.31x / 1.29x):
      `results/tables/ceiling_cpu/README.md`.
    count_samples: the samples (the last `count_samples` of n_samples) on which |S(e) ∩ κ| is
      counted, and count_near: how many of those sphere samples (the nearest to any κ's box) are
      tested: both give a lower bound of the full count, so CHS never prunes on it falsely.
    """

    alpha: float = 10.0
    beta: float = 3.0
    count_samples: int = 2
    count_near: int = 16

    def __post_init__(self):
        super().__post_init__()
        check_nonnegative(self, "alpha", "beta")
        if not 1 <= self.count_samples <= self.n_samples:
            raise config_error("count_samples", self.count_samples,
                               f"in [1, n_samples={self.n_samples}]")
        if self.count_near < 1:
            raise config_error("count_near", self.count_near, ">= 1")


def hypothesis_voxels(grid: VoxelGrid, robot: robot_lib.Robot, q_col, first_link,
                      region) -> jax.Array:
    """bool (X, Y, Z): voxels of links >= first_link at q_col inside `region`."""
    return link_voxels(grid, robot, q_col, first_link) & region


def add_hypothesis(data: CostData, slot, mask, key) -> CostData:
    """Write the voxels of `mask` into hypothesis `slot` (subsampled to K when larger)."""
    k = data.kappa_idx.shape[-2]
    flat = mask.reshape(-1)
    prio = jnp.where(flat, jax.random.uniform(key, flat.shape), 2.0)
    neg, order = jax.lax.top_k(-prio, k)
    chosen = -neg < 2.0
    idx = jnp.stack(jnp.unravel_index(order, mask.shape), axis=-1).astype(jnp.int32)
    exact = jnp.sum(flat) <= k
    return data.replace(
        kappa_idx=data.kappa_idx.at[slot].set(idx),
        kappa_valid=data.kappa_valid.at[slot].set(chosen),
        kappa_exact=data.kappa_exact.at[slot].set(exact),
    )


def chs_validity(counts, sizes, exact):
    """P(v(e) = 1 | κ) = Π_i (1 - |S(e) ∩ κ_i| / |κ_i|) over (..., H); empty sets are ignored.

    A subsampled set (exact False) is capped below 1 so that it never proves invalidity alone.
    The product is taken in slot order, one factor at a time, so that unused (empty) slots, whose
    factor is exactly 1, leave it bit for bit unchanged on any backend.
    """
    sizes = jnp.asarray(sizes, jnp.float32)
    frac = jnp.where(sizes > 0, counts / jnp.maximum(sizes, 1.0), 0.0)
    frac = jnp.where(exact, frac, jnp.minimum(frac, 1.0 - 1.0 / jnp.maximum(sizes + 1.0, 2.0)))
    p = jnp.ones(frac.shape[:-1], jnp.float32)
    for h in range(frac.shape[-1]):
        p = p * (1.0 - frac[..., h])
    return p


FLAT_BLOCK = 256  # voxels of the flat list tested per round of `kappa_counts`


def kappa_counts(grid: VoxelGrid, spheres, margin: float, kappa_idx, kappa_valid, n_near: int,
                 flat_idx=None, flat_set=None, block: int = FLAT_BLOCK):
    """|κ_h ∩ voxels(spheres)| for each edge and hypothesis: (M, H) int32.

    spheres: (M, N, 4) sphere samples of each edge; kappa_idx (H, K, 3), kappa_valid (H, K);
    flat_idx, flat_set: the same voxels as one list, the valid ones first (`flatten_sets`; made
    here when None).
    Each edge keeps the n_near samples closest to any set's bounding box (one selection shared by
    all sets) and tests them against every listed voxel (the world module's voxelization rule,
    exactly); a one-hot product sums the hits per set. When more than n_near samples reach some
    box the result is a lower bound of the count, so P(valid) is never under-estimated to 0.

    Shapes do not depend on how many sets or voxels are in use, so one compilation serves every
    plan of a trial: the boxes are visited up to the last non-empty slot and the flat list in
    rounds of `block` voxels up to its last valid one (loops with traced bounds; under vmap they
    run to the batch's largest bound, the other lanes' rounds adding nothing).
    """
    if flat_idx is None:
        flat_idx, flat_set = flatten_sets(kappa_idx, kappa_valid)
    n_sets = kappa_idx.shape[0]
    if n_sets == 0 or flat_idx.shape[0] == 0:  # no slots at all: nothing to count
        return jnp.zeros(spheres.shape[:1] + (n_sets,), jnp.int32)
    c, r = spheres[..., :3], spheres[..., 3]
    g = grid.world_to_index(c)
    reach = (r + jnp.linalg.norm(c - grid.index_to_world(g), axis=-1) + margin) / grid.voxel_size
    reach2 = reach * reach
    big = jnp.int32(1 << 20)
    lo = jnp.min(jnp.where(kappa_valid[..., None], kappa_idx, big), axis=1)  # (H, 3)
    hi = jnp.max(jnp.where(kappa_valid[..., None], kappa_idx, -big), axis=1)
    nonempty = jnp.any(kappa_valid, axis=-1)
    used = jnp.max(jnp.where(nonempty, jnp.arange(1, n_sets + 1), 0), initial=0)

    def nearer(h, score):  # squared gap to the nearest box minus reach^2
        gap = jnp.maximum(jnp.maximum(lo[h] - g, g - hi[h]), 0)
        term = jnp.sum(gap * gap, axis=-1).astype(jnp.float32) - reach2
        return jnp.minimum(score, jnp.where(nonempty[h], term, jnp.inf))

    score = jax.lax.fori_loop(0, used, nearer, jnp.full(reach.shape, jnp.inf))
    neg, sel = jax.lax.top_k(-score, min(n_near, spheres.shape[-2]))
    gs = jnp.take_along_axis(g, sel[..., None], axis=-2)  # (M, n, 3)
    rs = jnp.where(-neg <= 0.0, jnp.take_along_axis(reach2, sel, axis=-1), -1.0)

    size = -(-flat_idx.shape[0] // block) * block
    pad = size - flat_idx.shape[0]
    flat_idx = jnp.concatenate([flat_idx, jnp.zeros((pad, 3), flat_idx.dtype)])
    flat_set = jnp.concatenate([flat_set, jnp.full((pad,), -1, flat_set.dtype)])
    n_rounds = (jnp.sum(flat_set >= 0) + block - 1) // block

    def count_round(i, counts):
        idx = jax.lax.dynamic_slice_in_dim(flat_idx, i * block, block)
        st = jax.lax.dynamic_slice_in_dim(flat_set, i * block, block)
        # One sample at a time in exact int32 arithmetic: the (M, block) test fuses, where a
        # (M, block, n, 3) difference array would be built in memory (7x slower on a CPU).
        inside = jnp.zeros((g.shape[0], block), bool)
        for k in range(sel.shape[-1]):
            d = idx[None] - gs[:, None, k, :]
            inside |= jnp.sum(d * d, axis=-1).astype(jnp.float32) <= rs[:, None, k]
        inside &= (st >= 0) & grid.contains(idx)
        member = st[:, None] == jnp.arange(n_sets)  # (block, H)
        return counts + jnp.dot(inside.astype(jnp.float32), member.astype(jnp.float32),
                                precision=jax.lax.Precision.HIGHEST)  # sums of 0/1: exact

    counts = jax.lax.fori_loop(0, n_rounds, count_round,
                               jnp.zeros((g.shape[0], n_sets), jnp.float32))
    return counts.astype(jnp.int32)


class CHS(LatticePlanner):
    """`planner=chs`."""

    name = "chs"
    adds_hypotheses = True

    def __init__(self, grid, robot, config: CHSConfig = CHSConfig()):
        super().__init__(grid, robot, config)

    def occupancy(self, with_predictor: bool) -> OccupancyUse | None:
        return OccupancyUse(self.config.beta) if with_predictor and self.config.beta > 0 else None

    def edge_terms(self, batch: EdgeBatch, resolution):
        cfg, data = self.config, batch.data
        n = batch.spheres.shape[1]
        tail = batch.spheres[:, n - cfg.count_samples:].reshape(batch.spheres.shape[0], -1, 4)
        count = kappa_counts(self.grid, tail, swept_margin(self.grid), data.kappa_idx,
                             data.kappa_valid, cfg.count_near, data.flat_idx, data.flat_set)
        sizes = jnp.sum(data.kappa_valid, axis=-1)
        p_valid = chs_validity(count, sizes, data.kappa_exact)
        penalty = cfg.alpha * (1.0 / jnp.maximum(p_valid, 1e-12) - 1.0)
        return penalty, attempted(batch) | (p_valid <= 0.0)

    def fold_contact(self, data: CostData, record: ContactRecord) -> CostData:
        data = jax.lax.cond(
            record.observed,
            lambda d: add_invalid_edge(d, record.invalid_slot, record.z_abs, record.action),
            lambda d: d, data)
        mask = hypothesis_voxels(self.grid, self.robot, record.q_col, record.first_link,
                                 record.region)
        return jax.lax.cond(record.observed,
                            lambda d: add_hypothesis(d, record.kappa_slot, mask, record.key),
                            lambda d: d, data)


__all__ = ["CHS", "CHSConfig", "add_hypothesis", "chs_validity", "hypothesis_voxels",
           "kappa_counts"]
