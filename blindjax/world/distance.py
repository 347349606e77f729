"""Exact Euclidean distance fields over voxel grids (separable squared EDT)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from blindjax import errors
from blindjax.world.grid import VoxelGrid, check_grid

NO_OBSTACLE = 1e3
_INF = 1 << 29


def _min_convolve(f: jax.Array) -> jax.Array:
    """out[i, ...] = min_j f[j, ...] + (i - j)^2 along axis 0 (int32, O(N^2) per line).

    One elementwise minimum per offset d = i - j (a loop of 2N - 1 steps over f padded with
    _INF) rather than one reduction over j for each i: the same integers. XLA's GPU compiler
    took 77 s over the batched reduction (H100, 200 scenes of 64 x 64 x 48, 2026-12-24); the
    loop's body is one elementwise fusion. On 2 CPU cores it is also faster (2.1 s against
    2.8 s for 8 scenes x 6 levels).
    """
    n = f.shape[0]
    pad = jnp.full((n - 1,) + f.shape[1:], _INF, jnp.int32)
    padded = jnp.concatenate([pad, f, pad])

    def offset(k, out):
        d = k - (n - 1)
        shifted = jax.lax.dynamic_slice_in_dim(padded, n - 1 - d, n, axis=0)  # f[i - d]
        return jnp.minimum(out, shifted + d * d)

    return jax.lax.fori_loop(0, 2 * n - 1, offset, f)


def squared_index_distance(occupancy: jax.Array) -> jax.Array:
    """int32 (X, Y, Z): squared index distance to the nearest True voxel; 2^29 where none."""
    f = jnp.where(occupancy, 0, _INF).astype(jnp.int32)
    for axis in range(3):
        f = jnp.moveaxis(_min_convolve(jnp.moveaxis(f, axis, 0)), 0, axis)
    return jnp.minimum(f, _INF)


def lattice_distance(d2: jax.Array, voxel_size: float) -> jax.Array:
    """Metres between lattice points from their squared index distance (float32)."""
    return jnp.sqrt(d2.astype(jnp.float32)) * jnp.float32(voxel_size)


@jax.jit
def _distance_field(grid: VoxelGrid, occupancy: jax.Array) -> jax.Array:
    d2 = squared_index_distance(occupancy)
    return jnp.where(d2 >= _INF, jnp.float32(NO_OBSTACLE), lattice_distance(d2, grid.voxel_size))


def distance_field(grid: VoxelGrid, occupancy) -> jax.Array:
    """float32 (X, Y, Z): distance from each voxel centre to the nearest occupied voxel centre.

    occupancy: bool (X, Y, Z). Occupied voxels get 0; a grid with nothing occupied gets
    NO_OBSTACLE (1e3 m) everywhere. vmap over scenes for batches.
    """
    check_grid(grid, occupancy, "occupancy")
    if np.ndim(occupancy) != 3:
        raise ValueError(f"occupancy must have shape {grid.shape}, got {np.shape(occupancy)}; "
                         "use jax.vmap for batches")
    if errors.is_concrete(occupancy):
        occupancy = jnp.asarray(occupancy)
    if occupancy.dtype != jnp.bool_:
        raise ValueError(f"occupancy must be bool, got dtype {occupancy.dtype}")
    return _distance_field(grid, occupancy)
