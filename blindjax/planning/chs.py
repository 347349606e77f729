"""Collision Hypothesis Sets and the store of invalidated edges (shared with CMAX's χ).

A contact at q_col whose most proximal link in contact is k adds κ = the voxels of links k..6 at
q_col (the voxelization rule with the swept margin, so κ holds every voxel that could have
triggered the detection), restricted to the unknown region, minus known-free. At least one voxel
of κ is occupied. Every free sweep is subtracted from every κ. A κ larger than the capacity K is
kept as a uniform random subsample and marked inexact (it then biases costs but never prunes).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax.planning.costs import CostData, flatten_sets
from blindjax.world import VoxelGrid, sphere_voxels, swept_margin


def hypothesis_voxels(grid: VoxelGrid, robot: robot_lib.Robot, q_col, first_link,
                      region) -> jax.Array:
    """bool (X, Y, Z): voxels of links >= first_link at q_col inside `region`."""
    spheres = robot_lib.link_spheres(robot, q_col)
    keep = robot.sphere_link >= first_link
    # Spheres of links before first_link are moved far outside the grid, where nothing stamps.
    spheres = jnp.where(keep[:, None], spheres, jnp.array([1e3, 1e3, 1e3, 0.0]))
    max_radius = float(np.max(np.asarray(robot.sphere_radius)))  # robot is closed over: concrete
    mask = sphere_voxels(grid, spheres, swept_margin(grid), max_radius)
    return mask & region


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


def subtract_free(data: CostData, free) -> CostData:
    """κ_i <- κ_i minus known-free voxels, for every hypothesis."""
    i = data.kappa_idx
    is_free = free[i[..., 0], i[..., 1], i[..., 2]]
    return data.replace(kappa_valid=data.kappa_valid & ~is_free)


def add_invalid_edge(data: CostData, slot, z_abs, action) -> CostData:
    """Record an attempted and invalidated (vertex, action) pair."""
    return data.replace(
        invalid_z=data.invalid_z.at[slot].set(z_abs.astype(jnp.int32)),
        invalid_action=data.invalid_action.at[slot].set(jnp.int32(action)),
        invalid_valid=data.invalid_valid.at[slot].set(True),
    )


def pack_sets(data: CostData, n_sets: int) -> CostData:
    """Keep the first n_sets hypothesis slots, each set's valid voxels moved to the front, trim
    the voxel axis to the largest set and list all sets' voxels in `flat_idx`/`flat_set`, each
    rounded up to a power of two (few shapes compile). Counts are unchanged: dropped slots are
    invalid.
    """
    valid = data.kappa_valid[..., :n_sets, :]
    order = jnp.argsort(~valid, axis=-1, stable=True)
    idx = jnp.take_along_axis(data.kappa_idx[..., :n_sets, :, :], order[..., None], axis=-2)
    valid = jnp.take_along_axis(valid, order, axis=-1)
    sizes = jnp.sum(valid, axis=-1)
    k = _pow2_at_least(int(jnp.max(sizes, initial=0)), valid.shape[-1])
    p = _pow2_at_least(int(jnp.max(jnp.sum(sizes, axis=-1), initial=0)), n_sets * k)
    idx, valid = idx[..., :k, :], valid[..., :k]
    flat_idx, flat_set = flatten_sets(idx, valid, p)
    return data.replace(kappa_idx=idx, kappa_valid=valid, kappa_exact=data.kappa_exact[..., :n_sets],
                        flat_idx=flat_idx, flat_set=flat_set)


def _pow2_at_least(n: int, cap: int) -> int:
    return min(1 << max(n - 1, 0).bit_length(), cap)
