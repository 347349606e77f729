"""Axis-aligned voxel grids: voxel (i, j, k) has centre `origin + (idx + 0.5) * voxel_size`."""

from __future__ import annotations

import math

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from blindjax import errors

VOXEL_SIZE = 0.02


@flax.struct.dataclass(frozen=True)
class VoxelGrid:
    """A voxel lattice over a box of the world.

    Fields:
      origin: (3,) world position of the grid's minimum corner (not a voxel centre).
      voxel_size: static edge length in metres.
      shape: static (X, Y, Z) voxel counts.

    `VoxelGrid(origin, voxel_size, shape)` validates its fields and makes a list, tuple or numpy
    origin a float32 (3,) jax array. A jax array or tracer origin is kept as it is: JAX rebuilds
    the grid with tracers, abstract values, batched arrays or placeholders as `origin`.
    """

    origin: jax.Array
    voxel_size: float = flax.struct.field(pytree_node=False)
    shape: tuple[int, int, int] = flax.struct.field(pytree_node=False)

    def __post_init__(self):
        if isinstance(self.origin, (list, tuple, np.ndarray)):
            object.__setattr__(self, "origin", _as_origin(self.origin))
        object.__setattr__(self, "voxel_size", _as_voxel_size(self.voxel_size))
        object.__setattr__(self, "shape", _as_shape(self.shape))

    @classmethod
    def create(cls, origin, shape, voxel_size: float = VOXEL_SIZE) -> VoxelGrid:
        """Validated constructor: origin (3,), shape three positive ints, voxel_size > 0.

        Unlike the direct constructor it also checks a concrete jax array origin.
        """
        if isinstance(origin, jax.Array) and errors.is_concrete(origin):
            origin = np.asarray(origin)
        return cls(origin, voxel_size, shape)

    @property
    def size(self) -> int:
        """Number of voxels X * Y * Z."""
        return int(np.prod(self.shape))

    def centers(self) -> jax.Array:
        """(X, Y, Z, 3) world centres of all voxels."""
        axes = [jnp.arange(n, dtype=jnp.int32) for n in self.shape]
        idx = jnp.stack(jnp.meshgrid(*axes, indexing="ij"), axis=-1)
        return self.index_to_world(idx)

    def world_to_index(self, p) -> jax.Array:
        """(..., 3) world points -> (..., 3) int32 index of the nearest voxel centre (unclipped)."""
        p = jnp.asarray(p, jnp.float32)
        return jnp.floor((p - self.origin) / self.voxel_size).astype(jnp.int32)

    def index_to_world(self, idx) -> jax.Array:
        """(..., 3) integer indices -> (..., 3) float32 voxel centres (any index, in grid or not)."""
        idx = jnp.asarray(idx).astype(jnp.float32)
        return self.origin + (idx + 0.5) * self.voxel_size

    def contains(self, idx) -> jax.Array:
        """(..., 3) integer indices -> (...,) bool, True inside the grid."""
        idx = jnp.asarray(idx)
        hi = jnp.asarray(self.shape, idx.dtype)
        return jnp.all((idx >= 0) & (idx < hi), axis=-1)

    def clip(self, idx) -> jax.Array:
        """(..., 3) integer indices clipped into the grid (the nearest in-grid voxel)."""
        idx = jnp.asarray(idx)
        return jnp.clip(idx, 0, jnp.asarray(self.shape, idx.dtype) - 1)

    def flat_index(self, idx) -> jax.Array:
        """(..., 3) indices -> (...,) int32 row-major flat index; `size` (out of range) outside."""
        idx = jnp.asarray(idx, jnp.int32)
        _, ny, nz = self.shape
        flat = (idx[..., 0] * ny + idx[..., 1]) * nz + idx[..., 2]
        return jnp.where(self.contains(idx), flat, self.size)


def region_slices(offset, shape) -> tuple[slice, slice, slice]:
    """The slices of a sub-grid (the unknown region): voxels offset .. offset + shape."""
    return tuple(slice(int(o), int(o) + int(s)) for o, s in zip(offset, shape))


def crop(volume, offset, shape):
    """(..., X, Y, Z) -> (..., *shape): the sub-grid at `offset` (what the predictors see)."""
    return volume[(Ellipsis,) + region_slices(offset, shape)]


def paste(volume, patch, offset):
    """`volume` (..., X, Y, Z) with its sub-grid at `offset` replaced by `patch` (..., X', Y',
    Z'): the inverse of `crop` (jax arrays)."""
    return volume.at[(Ellipsis,) + region_slices(offset, patch.shape[-3:])].set(patch)


def _as_origin(value) -> jax.Array:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"origin must be three numbers (x, y, z), got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"origin must have shape (3,), got shape {arr.shape}: {value!r}")
    if not np.isfinite(arr).all():
        raise ValueError(f"origin must be finite, got {arr.tolist()}")
    return jnp.asarray(arr, jnp.float32)


def _as_voxel_size(value) -> float:
    try:
        size = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"voxel_size must be a positive number, got {value!r}") from None
    if not (math.isfinite(size) and size > 0.0):
        raise ValueError(f"voxel_size must be positive and finite, got {value!r}")
    return size


def _as_shape(value) -> tuple[int, int, int]:
    try:
        dims = tuple(int(n) for n in value)
        exact = dims == tuple(value)  # False for 2.5 or "2"
    except (TypeError, ValueError):
        exact = False
    if not exact or len(dims) != 3 or min(dims) < 1:
        raise ValueError(f"shape must be three positive integers, got {value!r}")
    return dims


def check_grid(grid: VoxelGrid, other, name: str = "array", other_grid_name: str = "grid"):
    """Raise ValueError unless `other` (a VoxelGrid or an array of shape (..., X, Y, Z)) matches.

    Grids match when voxel_size and shape agree and, where both origins are concrete, origins
    agree to 1e-6 m. An array matches when its trailing three dimensions equal `grid.shape`.
    """
    if isinstance(other, VoxelGrid):
        if other.shape != grid.shape or other.voxel_size != grid.voxel_size:
            raise ValueError(
                f"{name} (shape {other.shape}, voxel_size {other.voxel_size}) does not match "
                f"{other_grid_name} (shape {grid.shape}, voxel_size {grid.voxel_size})")
        if errors.is_concrete(grid.origin) and errors.is_concrete(other.origin):
            a, b = np.asarray(grid.origin), np.asarray(other.origin)
            if a.shape != b.shape or not np.allclose(a, b, rtol=0.0, atol=1e-6):
                raise ValueError(
                    f"{name} has origin {b.tolist()} but {other_grid_name} has origin {a.tolist()}")
        return
    shape = tuple(np.shape(other))
    if len(shape) < 3 or shape[-3:] != grid.shape:
        raise ValueError(
            f"{name} has shape {shape} but {other_grid_name} has shape {grid.shape} "
            f"(expected (..., {', '.join(map(str, grid.shape))}))")
