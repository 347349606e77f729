"""Exact Euclidean distance fields over voxel grids (separable squared EDT)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from blindjax import errors
from blindjax.world.grid import VoxelGrid, check_grid

NO_OBSTACLE = 1e3
_INF = 1 << 29
_CHUNK_ELEMENTS = 1 << 24


def _min_convolve(f: jax.Array) -> jax.Array:
    """out[i, ...] = min_j f[j, ...] + (i - j)^2 along axis 0 (int32, O(N^2) per line)."""
    n = f.shape[0]
    j = jnp.arange(n, dtype=jnp.int32)

    def row(i):
        off = (i - j) ** 2
        return jnp.min(f + off.reshape((n,) + (1,) * (f.ndim - 1)), axis=0)

    batch = max(1, min(n, _CHUNK_ELEMENTS // max(1, f.size)))
    return jax.lax.map(row, j, batch_size=batch)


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
