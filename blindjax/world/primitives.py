"""Obstacle primitives (capsule, box, cylinder), their exact signed distances and rasterization.

Capsule and cylinder axes are local z with size = (radius, half_length, 0); a box's size is its
half extents. `pose` maps local to world coordinates.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from blindjax import errors
from blindjax.world.grid import VoxelGrid

CAPSULE, BOX, CYLINDER = 0, 1, 2
KIND_NAMES = {CAPSULE: "capsule", BOX: "box", CYLINDER: "cylinder"}


@flax.struct.dataclass(frozen=True)
class Primitives:
    """A padded set of N primitives.

    Fields:
      kind: (N,) int32, CAPSULE / BOX / CYLINDER.
      pose: (N, 4, 4) float32 local-to-world transforms.
      size: (N, 3) float32, (radius, half_length, 0) or box half extents.
      valid: (N,) bool; padding entries are False and never occupy anything.
    """

    kind: jax.Array
    pose: jax.Array
    size: jax.Array
    valid: jax.Array

    @property
    def n(self) -> int:
        return self.kind.shape[-1]


def _rows(name: str, value, width: int | None) -> np.ndarray:
    arr = errors.as_array(name, value, None if width is None else (width,))
    if width is None:
        return arr.reshape(-1)
    if arr.ndim > 2:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {arr.shape}")
    return arr.reshape(-1, width)


def _nonnegative(name: str, arr: np.ndarray) -> None:
    bad = np.argwhere(arr < 0.0)
    if len(bad):
        i = tuple(int(v) for v in bad[0])
        raise ValueError(f"{name} must be >= 0, got {arr[i]} at index {i}")


def frame_from_z(axis, xp=jnp):
    """(..., 3) unit axes -> (..., 3, 3) rotations whose third column is the axis (Duff et al.).

    xp: the array module, jax.numpy (traceable) or numpy (float64 constructors)."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    sign = xp.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    e1 = xp.stack([1.0 + sign * x * x * a, sign * b, -sign * x], axis=-1)
    e2 = xp.stack([b, sign + y * y * a, -y], axis=-1)
    return xp.stack([e1, e2, axis], axis=-1)


def _pose(rotation: np.ndarray, center: np.ndarray) -> np.ndarray:
    pose = np.zeros((len(center), 4, 4))
    pose[:, :3, :3] = rotation
    pose[:, :3, 3] = center
    pose[:, 3, 3] = 1.0
    return pose


def _make(kind: int, pose: np.ndarray, size: np.ndarray) -> Primitives:
    n = len(pose)
    return Primitives(
        kind=jnp.full((n,), kind, jnp.int32),
        pose=jnp.asarray(pose, jnp.float32),
        size=jnp.asarray(size, jnp.float32),
        valid=jnp.ones((n,), bool),
    )


def _segment(kind: int, p0, p1, radius) -> Primitives:
    name = KIND_NAMES[kind]
    p0, p1 = _rows(f"{name} p0", p0, 3), _rows(f"{name} p1", p1, 3)
    radius = _rows(f"{name} radius", radius, None)
    _nonnegative(f"{name} radius", radius)
    try:
        p0, p1, radius = np.broadcast_arrays(p0, p1, radius[:, None])
    except ValueError:
        raise ValueError(
            f"{name} p0 {p0.shape}, p1 {p1.shape} and radius {radius.shape} do not broadcast"
        ) from None
    radius = radius[:, 0]
    delta = p1 - p0
    length = np.linalg.norm(delta, axis=-1)
    axis = np.where(length[:, None] > 0.0, delta / np.maximum(length, 1e-300)[:, None],
                    np.array([0.0, 0.0, 1.0]))
    size = np.stack([radius, 0.5 * length, np.zeros_like(radius)], axis=-1)
    return _make(kind, _pose(frame_from_z(axis, np), 0.5 * (p0 + p1)), size)


def capsule(p0, p1, radius) -> Primitives:
    """Capsules around segments p0 -> p1: p0, p1 (3,) or (N, 3), radius scalar or (N,)."""
    return _segment(CAPSULE, p0, p1, radius)


def cylinder(p0, p1, radius) -> Primitives:
    """Flat-ended cylinders whose axis runs from p0 to p1 (shapes as in `capsule`)."""
    return _segment(CYLINDER, p0, p1, radius)


def box(center, rotation, half_extents) -> Primitives:
    """Oriented boxes: center (3,)/(N, 3), rotation None/(3, 3)/(N, 3, 3), half_extents (3,)/(N, 3)."""
    center = _rows("box center", center, 3)
    half = _rows("box half_extents", half_extents, 3)
    _nonnegative("box half_extents", half)
    if rotation is None:
        rot = np.eye(3)[None]
    else:
        rot = errors.as_array("box rotation", rotation, (3, 3)).reshape(-1, 3, 3)
        err = np.abs(np.einsum("nji,njk->nik", rot, rot) - np.eye(3)).max(axis=(1, 2))
        bad = np.flatnonzero((err > 1e-5) | (np.linalg.det(rot) < 0.0))
        if len(bad):
            raise ValueError(
                f"box rotation {bad[0]} is not a proper rotation: {rot[bad[0]].tolist()}")
    n = max(len(center), len(half), len(rot))
    try:
        center, half = (np.broadcast_to(a, (n, 3)) for a in (center, half))
        rot = np.broadcast_to(rot, (n, 3, 3))
    except ValueError:
        raise ValueError(
            f"box center {center.shape}, rotation {rot.shape} and half_extents {half.shape} "
            "do not broadcast") from None
    return _make(BOX, _pose(rot, center), half)


def concat(*prims: Primitives) -> Primitives:
    """Concatenate unbatched primitive sets (or one list of them) along N."""
    if len(prims) == 1 and isinstance(prims[0], (list, tuple)):
        prims = tuple(prims[0])
    if not prims:
        raise ValueError("concat needs at least one Primitives")
    shapes = [tuple(p.kind.shape) for p in prims]
    if any(len(s) != 1 for s in shapes):
        raise ValueError(f"concat takes unbatched Primitives (kind shape (N,)), got {shapes}")
    return jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=0), *prims)


def empty(n: int = 0) -> Primitives:
    """n invalid (padding) primitives."""
    eye = jnp.broadcast_to(jnp.eye(4, dtype=jnp.float32), (n, 4, 4))
    return Primitives(jnp.zeros((n,), jnp.int32), eye, jnp.zeros((n, 3), jnp.float32),
                      jnp.zeros((n,), bool))


def pad(prims: Primitives, n: int) -> Primitives:
    """Pad an unbatched set to exactly n primitives with invalid entries."""
    if prims.kind.ndim != 1:
        raise ValueError(f"pad takes unbatched Primitives, got kind shape {prims.kind.shape}")
    if n < prims.n:
        raise ValueError(f"cannot pad {prims.n} primitives down to n={n}")
    return concat(prims, empty(n - prims.n))


def check_primitives(prims: Primitives, name: str = "prims") -> None:
    """Raise ValueError unless the fields have consistent shapes (..., N), (..., N, 4, 4), ..."""
    lead = tuple(prims.kind.shape)
    want = {"kind": lead, "pose": lead + (4, 4), "size": lead + (3,), "valid": lead}
    for field, shape in want.items():
        got = tuple(getattr(prims, field).shape)
        if got != shape:
            raise ValueError(f"{name}.{field} has shape {got}, expected {shape} "
                             f"(from {name}.kind shape {lead})")
    if errors.is_concrete(prims.size):
        size = np.asarray(prims.size)
        errors.as_array(f"{name}.size", size)
        _nonnegative(f"{name}.size", size)


def _local(pose: jax.Array, points: jax.Array) -> jax.Array:
    rot, trans = pose[..., :3, :3], pose[..., :3, 3]
    return jnp.einsum("...ji,...j->...i", rot, points - trans, precision="highest")


def _sdf_capsule(p: jax.Array, size: jax.Array) -> jax.Array:
    z = jnp.clip(p[..., 2], -size[..., 1], size[..., 1])
    axis_pt = jnp.stack([jnp.zeros_like(z), jnp.zeros_like(z), z], axis=-1)
    return jnp.linalg.norm(p - axis_pt, axis=-1) - size[..., 0]


def _sdf_box(p: jax.Array, size: jax.Array) -> jax.Array:
    q = jnp.abs(p) - size
    outside = jnp.linalg.norm(jnp.maximum(q, 0.0), axis=-1)
    return outside + jnp.minimum(jnp.max(q, axis=-1), 0.0)


def _sdf_cylinder(p: jax.Array, size: jax.Array) -> jax.Array:
    q = jnp.stack([jnp.linalg.norm(p[..., :2], axis=-1) - size[..., 0],
                   jnp.abs(p[..., 2]) - size[..., 1]], axis=-1)
    outside = jnp.linalg.norm(jnp.maximum(q, 0.0), axis=-1)
    return outside + jnp.minimum(jnp.max(q, axis=-1), 0.0)


def signed_distance(prims: Primitives, points) -> jax.Array:
    """Exact signed distances: points (..., 3) -> (..., N); invalid primitives give +inf."""
    p = jnp.asarray(points, jnp.float32)[..., None, :]
    local = _local(prims.pose, p)
    d = jnp.where(prims.kind == BOX, _sdf_box(local, prims.size),
                  jnp.where(prims.kind == CYLINDER, _sdf_cylinder(local, prims.size),
                            _sdf_capsule(local, prims.size)))
    return jnp.where(prims.valid, d, jnp.inf)


@jax.jit
def _rasterize(grid: VoxelGrid, prims: Primitives) -> jax.Array:
    centers = grid.centers()
    half = 0.5 * grid.voxel_size

    def step(occ, prim):
        one = jax.tree.map(lambda x: x[None], prim)
        return occ | (signed_distance(one, centers)[..., 0] <= half), None

    occ, _ = jax.lax.scan(step, jnp.zeros(grid.shape, bool), prims)
    return occ


def rasterize(grid: VoxelGrid, prims: Primitives) -> jax.Array:
    """bool (X, Y, Z): voxels whose centre has signed distance <= voxel_size / 2 to a primitive.

    Takes an unbatched Primitives (N,); vmap it over batches of primitive sets or grids.
    """
    check_primitives(prims)
    if prims.kind.ndim != 1:
        raise ValueError(f"rasterize takes Primitives with kind shape (N,), got "
                         f"{prims.kind.shape}; use jax.vmap for batches")
    return _rasterize(grid, prims)
