"""Joint-space lattice: vertices `q_start + resolution * z`, z an int32 vector, 2D unit actions.

Action `a` (0 <= a < 2D) moves joint `a // 2` by `+1` unit if `a` is even and by `-1` if odd.
Only vertices with `z_min <= z <= z_max` exist (those inside the joint limits); the cost of the
geometric edge is `c_dist = ||q' - q|| = resolution[a // 2]`.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from blindjax import errors
from blindjax.planning import hashtable


@flax.struct.dataclass(frozen=True)
class Lattice:
    """A D-dimensional integer lattice of joint configurations (all fields may carry batch dims).

    Fields:
      q_start: (D,) float32 configuration of vertex z = 0 (the search start).
      resolution: (D,) float32 joint step per lattice unit, > 0.
      z_min: (D,) int32 lowest existing vertex coordinate, <= 0.
      z_max: (D,) int32 highest existing vertex coordinate, >= 0.
    """

    q_start: jax.Array
    resolution: jax.Array
    z_min: jax.Array
    z_max: jax.Array

    @property
    def dim(self) -> int:
        """D, the number of joints."""
        return int(self.q_start.shape[-1])

    @property
    def n_actions(self) -> int:
        """2D unit actions."""
        return 2 * self.dim

    @classmethod
    def create(cls, q_start, resolution, z_min, z_max) -> Lattice:
        """Validated constructor from explicit bounds (one scene: all arguments (D,))."""
        q_start = errors.as_array("q_start", q_start)
        dim = q_start.shape[-1] if q_start.ndim == 1 else -1
        if q_start.ndim != 1 or dim < 1:
            raise ValueError(f"q_start must have shape (D,), got {q_start.shape}")
        resolution = errors.as_array("resolution", resolution, (dim,))
        if resolution.shape != (dim,):
            raise ValueError(f"resolution must have shape ({dim},), got {resolution.shape}")
        if np.any(resolution <= 0):
            j = int(np.argmax(resolution <= 0))
            raise ValueError(f"resolution[{j}]={resolution[j]} must be positive")
        z_lo = _int_vector("z_min", z_min, dim)
        z_hi = _int_vector("z_max", z_max, dim)
        for j in range(dim):
            if not z_lo[j] <= 0 <= z_hi[j]:
                raise ValueError(
                    f"the start (z=0) is outside the lattice bounds on joint {j}: "
                    f"z_min[{j}]={z_lo[j]}, z_max[{j}]={z_hi[j]}")
        span = hashtable.max_span(dim)
        for j in range(dim):
            if z_hi[j] - z_lo[j] > span:
                raise ValueError(
                    f"joint {j} spans {z_hi[j] - z_lo[j] + 1} vertices (z_min={z_lo[j]}, "
                    f"z_max={z_hi[j]}); the {dim}-D hash key holds at most {span + 1} per joint "
                    f"({hashtable.key_bits(dim)} bits): coarsen the resolution or narrow the limits")
        return cls(jnp.asarray(q_start, jnp.float32), jnp.asarray(resolution, jnp.float32),
                   jnp.asarray(z_lo, jnp.int32), jnp.asarray(z_hi, jnp.int32))

    @classmethod
    def from_limits(cls, q_start, resolution, q_min, q_max) -> Lattice:
        """Lattice of the vertices inside [q_min, q_max] (joint limits), z = 0 at q_start.

        Raises ValueError naming the joint when q_start lies outside the limits or a joint spans
        more vertices than the hash key holds (1024 per joint for D = 5, 6).
        """
        q_start = errors.as_array("q_start", q_start)
        if q_start.ndim != 1:
            raise ValueError(f"q_start must have shape (D,), got {q_start.shape}")
        dim = q_start.shape[0]
        q_min = errors.as_array("q_min", q_min, (dim,)).reshape(dim)
        q_max = errors.as_array("q_max", q_max, (dim,)).reshape(dim)
        resolution = np.broadcast_to(errors.as_array("resolution", resolution), (dim,))
        for j in range(dim):
            if not q_min[j] <= q_start[j] <= q_max[j]:
                raise ValueError(f"q_start[{j}]={q_start[j]} is outside the joint limits "
                                 f"[{q_min[j]}, {q_max[j]}]")
            if resolution[j] <= 0:
                raise ValueError(f"resolution[{j}]={resolution[j]} must be positive")
        tol = 1e-9
        z_lo = np.ceil((q_min - q_start) / resolution - tol).astype(np.int64)
        z_hi = np.floor((q_max - q_start) / resolution + tol).astype(np.int64)
        return cls.create(q_start, resolution, z_lo, z_hi)


def _int_vector(name: str, value, dim: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.shape != (dim,):
        raise ValueError(f"{name} must have shape ({dim},), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{name} must be integer, got {arr}")
    return arr.astype(np.int64)


def action_delta(dim: int) -> np.ndarray:
    """(2D, D) int32 unit steps: row a is +e_{a//2} for even a, -e_{a//2} for odd a."""
    delta = np.zeros((2 * dim, dim), np.int32)
    delta[0::2][np.arange(dim), np.arange(dim)] = 1
    delta[1::2][np.arange(dim), np.arange(dim)] = -1
    return delta


def vertex(lattice: Lattice, z) -> jax.Array:
    """(..., D) int z -> (..., D) float32 configuration q_start + resolution * z."""
    return lattice.q_start + lattice.resolution * jnp.asarray(z).astype(jnp.float32)


def contains(lattice: Lattice, z) -> jax.Array:
    """(..., D) int z -> (...,) bool, True where the vertex exists."""
    return jnp.all((z >= lattice.z_min) & (z <= lattice.z_max), axis=-1)


def successor(z, action) -> jax.Array:
    """(..., D) z and (...,) action -> (..., D) z' (not bounds-checked)."""
    dim = z.shape[-1]
    return z + jnp.asarray(action_delta(dim))[action]


def edge_length(lattice: Lattice, action) -> jax.Array:
    """(...,) action -> (...,) c_dist = ||q' - q|| = resolution[action // 2]."""
    return lattice.resolution[action // 2]


def distance(lattice: Lattice, z, z_goal) -> jax.Array:
    """(..., D) z -> (...,) joint-space Euclidean distance ||resolution * (z - z_goal)||.

    Admissible and consistent for any edge cost >= c_dist (the triangle inequality).
    """
    d = lattice.resolution * (z - z_goal).astype(jnp.float32)
    return jnp.sqrt(jnp.sum(d * d, axis=-1))


def nearest_vertex(lattice: Lattice, q) -> tuple[jax.Array, jax.Array]:
    """(..., D) q -> (z (..., D) int32 nearest existing vertex, (...,) snap distance ||q(z) - q||).

    Per-joint rounding clipped to [z_min, z_max] is the Euclidean-nearest vertex of the box.
    """
    q = jnp.asarray(q, jnp.float32)
    z = jnp.round((q - lattice.q_start) / lattice.resolution).astype(jnp.int32)
    z = jnp.clip(z, lattice.z_min, lattice.z_max)
    return z, jnp.linalg.norm(vertex(lattice, z) - q, axis=-1)


def snap_goal(lattice: Lattice, q_goal) -> tuple[np.ndarray, float]:
    """Host-side goal vertex for one scene: (z_goal (D,) int32, goal-snap distance).

    The caller adds the final snap edge q(z_goal) -> q_goal. Raises ValueError naming the joint
    when q_goal is more than one resolution step outside the lattice's box of vertices.
    """
    dim = lattice.dim
    q_goal = errors.as_array("q_goal", q_goal, (dim,)).reshape(dim)
    lo = np.asarray(vertex(lattice, lattice.z_min), np.float64)
    hi = np.asarray(vertex(lattice, lattice.z_max), np.float64)
    res = np.asarray(lattice.resolution, np.float64)
    for j in range(dim):
        if not lo[j] - res[j] <= q_goal[j] <= hi[j] + res[j]:
            raise ValueError(f"q_goal[{j}]={q_goal[j]} is outside the lattice bounds "
                             f"[{lo[j]}, {hi[j]}]")
    z, d = nearest_vertex(lattice, q_goal)
    return np.asarray(z, np.int32), float(d)


def check_vertex(lattice: Lattice, z, name: str = "z_goal") -> np.ndarray:
    """Host check that integer z (..., D) lies in the lattice (and the start z=0 does too).

    Lattice and z may carry the same leading batch dims. Raises ValueError naming the value.
    """
    z_min = np.asarray(lattice.z_min)
    z_max = np.asarray(lattice.z_max)
    z = np.asarray(z)
    if z.shape != z_min.shape:
        raise ValueError(f"{name} must have shape {z_min.shape}, got {z.shape}")
    if not np.issubdtype(z.dtype, np.integer):
        if not np.all(np.isfinite(z)) or np.any(z != np.round(z)):
            raise ValueError(f"{name} must be integer, got {z}")
    z = z.astype(np.int64)
    bad = (z_min > 0) | (z_max < 0)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"the start (z=0) is outside the lattice bounds at index {idx}: "
                         f"z_min={z_min[idx]}, z_max={z_max[idx]}")
    bad = (z < z_min) | (z > z_max)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name}{list(idx)}={z[idx]} is outside the lattice bounds "
                         f"[{z_min[idx]}, {z_max[idx]}]")
    span = hashtable.max_span(z.shape[-1])
    if np.any(z_max - z_min > span):
        idx = tuple(int(i) for i in np.argwhere(z_max - z_min > span)[0])
        raise ValueError(f"lattice joint {idx} spans {z_max[idx] - z_min[idx] + 1} vertices; "
                         f"the hash key holds at most {span + 1}")
    return z.astype(np.int32)
