"""Robot voxelization, swept volumes and fast edge tests (the contract's robot voxelization rule).

A sphere (centre c, radius r) whose nearest lattice centre is g occupies the voxels v with
`|v - g| <= r + |c - g| + m`: m = 0 for a configuration, m = voxel_size / 4 for the samples
t = k / T (k = 1..T) of an edge. All comparisons are made on squared index distances,
`|d|^2 <= ((r + |c - g| + m) / voxel_size)^2`, through one helper, so that stamping, the
distance-field test and the per-voxel count agree exactly.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax import errors
from blindjax.world.grid import VoxelGrid, check_grid

SWEPT_MARGIN_FRACTION = 0.25


def swept_margin(grid: VoxelGrid) -> float:
    """m for swept volumes: voxel_size / 4."""
    return SWEPT_MARGIN_FRACTION * grid.voxel_size


def _reach(grid: VoxelGrid, spheres: jax.Array, margin: float):
    """(..., S, 4) -> (g index (..., S, 3) int32, squared reach in voxels (..., S) float32)."""
    c, r = spheres[..., :3], spheres[..., 3]
    g = grid.world_to_index(c)
    reach = (r + jnp.linalg.norm(c - grid.index_to_world(g), axis=-1) + margin) / grid.voxel_size
    return g, reach * reach


def _window(grid: VoxelGrid, max_radius: float, margin: float) -> np.ndarray:
    """(K, 3) int32 static offsets that any sphere of radius <= max_radius can reach."""
    reach = (max_radius + 0.5 * math.sqrt(3.0) * grid.voxel_size + margin) / grid.voxel_size
    reach = reach * (1.0 + 1e-4) + 1e-4
    w = math.floor(reach)
    ax = np.arange(-w, w + 1, dtype=np.int32)
    off = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    return off[(off.astype(np.float64) ** 2).sum(-1) <= reach * reach]


def _check_spheres(name: str, spheres) -> jax.Array:
    errors.check_shape_tail(name, spheres, (4,))
    if np.ndim(spheres) < 2:
        raise ValueError(f"{name} must have shape (..., S, 4), got {np.shape(spheres)}")
    if errors.is_concrete(spheres):
        arr = errors.as_array(name, spheres)
        bad = np.argwhere(arr[..., 3] < 0.0)
        if len(bad):
            i = tuple(int(v) for v in bad[0])
            raise ValueError(f"{name} has a negative radius {arr[i + (3,)]} at index {i}")
    return jnp.asarray(spheres, jnp.float32)


def _concrete_max_radius(spheres, what: str) -> float:
    if not errors.is_concrete(spheres):
        raise ValueError(f"{what} is traced: pass max_radius (a Python float) explicitly")
    return float(np.max(np.asarray(spheres)[..., 3], initial=0.0))


@functools.partial(jax.jit, static_argnames=("margin", "max_radius"))
def _stamp(grid: VoxelGrid, spheres: jax.Array, margin: float, max_radius: float) -> jax.Array:
    offsets = _window(grid, max_radius, margin)
    g, reach2 = _reach(grid, spheres, margin)
    d2 = jnp.asarray((offsets.astype(np.int64) ** 2).sum(-1), jnp.float32)
    flat = grid.flat_index(g[..., None, :] + jnp.asarray(offsets))
    flat = jnp.where(d2 <= reach2[..., None], flat, grid.size)
    lead = spheres.shape[:-2]
    flat = flat.reshape((-1, flat.shape[-2] * flat.shape[-1]))

    def one(f):
        return jnp.zeros((grid.size,), bool).at[f].set(True, mode="drop")

    return jax.vmap(one)(flat).reshape(lead + grid.shape)


def sphere_voxels(grid: VoxelGrid, spheres, margin: float = 0.0,
                  max_radius: float | None = None) -> jax.Array:
    """bool (..., X, Y, Z): voxels occupied by spheres (..., S, 4) under the voxelization rule.

    Each sphere is stamped through a fixed window of offsets sized for `max_radius` (default:
    the largest radius in `spheres`, which must then be concrete). Radii above max_radius are
    truncated to the window.
    """
    spheres = _check_spheres("spheres", spheres)
    if max_radius is None:
        max_radius = _concrete_max_radius(spheres, "spheres")
    margin = float(margin)
    return _stamp(grid, spheres, margin, float(max_radius))


@functools.partial(jax.jit, static_argnames=("margin",))
def _hit(grid: VoxelGrid, dist_field: jax.Array, spheres: jax.Array, margin: float) -> jax.Array:
    """dist_field (X, Y, Z) -> (..., S); stacked fields (X, Y, Z, C) -> (..., S, C)."""
    g, reach2 = _reach(grid, spheres, margin)
    inside = grid.clip(g)
    e = dist_field[inside[..., 0], inside[..., 1], inside[..., 2]] / jnp.float32(grid.voxel_size)
    outside2 = jnp.sum(jnp.square((g - inside).astype(jnp.float32)), axis=-1)
    if dist_field.ndim == 4:
        outside2, reach2 = outside2[..., None], reach2[..., None]
    return jnp.round(e * e) + outside2 <= reach2


def spheres_hit(grid: VoxelGrid, dist_field, spheres, margin: float = 0.0) -> jax.Array:
    """bool (..., S): does sphere s's voxel set contain an occupied voxel?

    dist_field: (X, Y, Z) from `distance_field`. Exact when g lies in the grid. Outside it the
    test uses the clipped voxel g' and the lower bound |v - g|^2 >= EDT(g')^2 + |g - g'|^2, so it
    may report a hit that is not there but never misses one.
    """
    spheres = _check_spheres("spheres", spheres)
    return _hit(grid, _check_field(grid, dist_field), spheres, float(margin))


def spheres_hit_fields(grid: VoxelGrid, dist_fields, spheres, margin: float = 0.0) -> jax.Array:
    """bool (..., S, C): `spheres_hit` against C distance fields stacked channels-last.

    dist_fields: (X, Y, Z, C). One lookup reads a voxel's C distances together, which is what
    makes testing against several fields at once (the Ŵ levels) cheaper than C separate tests.
    """
    spheres = _check_spheres("spheres", spheres)
    if np.ndim(dist_fields) != 4 or tuple(np.shape(dist_fields)[:3]) != tuple(grid.shape):
        raise ValueError(f"dist_fields must have shape {grid.shape} + (C,), got "
                         f"{np.shape(dist_fields)}")
    return _hit(grid, jnp.asarray(dist_fields, jnp.float32), spheres, float(margin))


def _check_field(grid: VoxelGrid, dist_field) -> jax.Array:
    check_grid(grid, dist_field, "dist_field")
    if np.ndim(dist_field) != 3:
        raise ValueError(f"dist_field must have shape {grid.shape}, got {np.shape(dist_field)}; "
                         "use jax.vmap for batches of scenes")
    return jnp.asarray(dist_field, jnp.float32)


def _check_q(name: str, q, n_dof: int) -> jax.Array:
    errors.check_shape_tail(name, q, (n_dof,))
    errors.check_finite(name, q)
    return jnp.asarray(q, jnp.float32)


def _n_dof(robot) -> int:
    return int(np.shape(robot.q_min)[-1])


def _edge_configs(q0: jax.Array, q1: jax.Array, n: int) -> jax.Array:
    """(..., n, dof) configurations at t = k / n, k = 1..n."""
    t = (jnp.arange(1, n + 1, dtype=jnp.float32) / n)[:, None]
    return (1.0 - t) * q0[..., None, :] + t * q1[..., None, :]


@jax.jit
def _frames_and_spheres(robot, q):
    return robot_lib.link_frames(robot, q), robot_lib.link_spheres(robot, q)


def lever_arms(robot) -> np.ndarray:
    """(dof, S) float64 bound on each sphere centre's distance from each joint axis, for all q.

    With standard DH (joint j turns about z of frame j-1 through its origin o_{j-1}; link i rigid
    in frame i), for a sphere centre c on link i:
      i < j: 0;  i == j: its (invariant) distance from axis j;
      i > j: dist(o_j, axis j) + sum_{k=j+1}^{i-1} |o_k - o_{k-1}| + |c - o_{i-1}|,
    each term being invariant under q. Evaluated once at q = 0.
    """
    dof = _n_dof(robot)
    q = jnp.zeros((dof,), jnp.float32)
    frames, spheres = _frames_and_spheres(robot, q)
    frames = np.asarray(frames, np.float64)
    c = np.asarray(spheres, np.float64)[:, :3]
    link = np.asarray(robot.sphere_link).astype(int)
    o, rot = frames[:, :3, 3], frames[:, :3, :3]
    seg = np.linalg.norm(np.diff(o, axis=0), axis=-1)

    def axis_dist(j, p):
        local = rot[j - 1].T @ (p - o[j - 1])
        return float(np.hypot(local[0], local[1]))

    arms = np.zeros((dof, len(c)))
    for s, i in enumerate(link):
        for j in range(1, min(i, dof) + 1):
            if i == j:
                arms[j - 1, s] = axis_dist(j, c[s])
            else:
                arms[j - 1, s] = (axis_dist(j, o[j]) + seg[j:i - 1].sum()
                                  + np.linalg.norm(c[s] - o[i - 1]))
    return arms


def n_samples(robot, grid: VoxelGrid, q0, q1) -> int:
    """Smallest T (host int, max over any batch) for which the lever-arm bound guarantees that
    no sphere centre travels more than voxel_size / 2 (path length) between samples.

    A sphere's path length along the straight joint-space edge is at most
    sum_j |q1_j - q0_j| * lever_arms(robot)[j, s]; T = ceil(2 * max_s bound / voxel_size), >= 1.
    """
    dof = _n_dof(robot)
    for name, q in (("q0", q0), ("q1", q1)):
        errors.check_shape_tail(name, q, (dof,))
    dq = np.abs(errors.as_array("q1", q1) - errors.as_array("q0", q0)).reshape(-1, dof)
    travel = float((dq @ lever_arms(robot)).max(initial=0.0))
    return max(1, math.ceil(2.0 * travel / grid.voxel_size))


def _robot_max_radius(robot) -> float:
    radius = robot.sphere_radius
    if not errors.is_concrete(radius):
        raise ValueError("robot.sphere_radius is traced: close over the robot instead of "
                         "passing it through jit/vmap")
    return float(np.max(np.asarray(radius)))


def _resolve_n(robot, grid, q0, q1, n) -> int:
    if n is None:
        if not (errors.is_concrete(q0) and errors.is_concrete(q1)):
            raise ValueError("n_samples must be given when q0/q1 are traced")
        return n_samples(robot, grid, q0, q1)
    if int(n) != n or int(n) < 1:
        raise ValueError(f"n_samples must be a positive integer, got {n}")
    return int(n)


def _broadcast(q0: jax.Array, q1: jax.Array):
    try:
        return jnp.broadcast_arrays(q0, q1)
    except ValueError:
        raise ValueError(f"q0 {q0.shape} and q1 {q1.shape} do not broadcast") from None


def _edge_spheres(robot, q0, q1, n) -> jax.Array:
    """(..., n, S, 4) spheres of the n samples of each edge."""
    return robot_lib.link_spheres(robot, _edge_configs(q0, q1, n))


def _flat_spheres(spheres: jax.Array) -> jax.Array:
    return spheres.reshape(spheres.shape[:-3] + (-1, 4))


@functools.partial(jax.jit, static_argnames=("max_radius",))
def _robot_voxels(grid, robot, q, max_radius):
    return _stamp(grid, robot_lib.link_spheres(robot, q), 0.0, max_radius)


@functools.partial(jax.jit, static_argnames=("n", "max_radius"))
def _swept_volume(grid, robot, q0, q1, n, max_radius):
    spheres = _flat_spheres(_edge_spheres(robot, q0, q1, n))
    return _stamp(grid, spheres, swept_margin(grid), max_radius)


@functools.partial(jax.jit, static_argnames=("n",))
def _edge_collision(grid, dist_field, robot, q0, q1, n):
    hit = jnp.any(_hit(grid, dist_field, _edge_spheres(robot, q0, q1, n), swept_margin(grid)),
                  axis=-1)
    t = jnp.arange(1, n + 1, dtype=jnp.float32) / n
    return jnp.any(hit, axis=-1), jnp.min(jnp.where(hit, t, jnp.inf), axis=-1)


@functools.partial(jax.jit, static_argnames=("n",))
def _swept_count(grid, robot, q0, q1, n, kappa_idx, kappa_valid):
    spheres = _flat_spheres(_edge_spheres(robot, q0, q1, n))
    return _count(grid, spheres, swept_margin(grid), kappa_idx, kappa_valid)


def robot_voxels(grid: VoxelGrid, robot, q) -> jax.Array:
    """bool (..., X, Y, Z): R(q), the voxels of configuration(s) q (..., dof) with m = 0."""
    q = _check_q("q", q, _n_dof(robot))
    return _robot_voxels(grid, robot, q, _robot_max_radius(robot))


def link_voxels(grid: VoxelGrid, robot, q, first_link=0) -> jax.Array:
    """bool (X, Y, Z): the voxels of links >= first_link at one configuration q (dof,), with the
    swept margin: every voxel whose contact could have stopped a motion at q (CHS's κ before the
    unknown region and known-free space are applied; the contact marks' candidates)."""
    spheres = robot_lib.link_spheres(robot, q)
    keep = robot.sphere_link >= first_link
    # Spheres of links before first_link are moved far outside the grid, where nothing stamps.
    spheres = jnp.where(keep[:, None], spheres, jnp.array([1e3, 1e3, 1e3, 0.0]))
    max_radius = float(np.max(np.asarray(robot.sphere_radius)))  # robot is closed over: concrete
    return sphere_voxels(grid, spheres, swept_margin(grid), max_radius)


def swept_volume(grid: VoxelGrid, robot, q0, q1, n_samples: int | None = None) -> jax.Array:
    """bool (..., X, Y, Z): S(q0, q1), the union of the samples' voxels with m = voxel_size / 4.

    q0, q1: (..., dof), broadcast together. n_samples defaults to `n_samples(robot, grid, q0, q1)`.
    """
    dof = _n_dof(robot)
    q0, q1 = _broadcast(_check_q("q0", q0, dof), _check_q("q1", q1, dof))
    n = _resolve_n(robot, grid, q0, q1, n_samples)
    return _swept_volume(grid, robot, q0, q1, n, _robot_max_radius(robot))


def edge_collision(grid: VoxelGrid, dist_field, robot, q0, q1,
                   n_samples: int | None = None) -> tuple[jax.Array, jax.Array]:
    """Does S(q0, q1) meet the occupancy behind dist_field? T * S distance-field gathers.

    q0, q1: (..., dof) broadcast together; dist_field (X, Y, Z) from `distance_field`.
    Returns hit bool (...) and first_fraction float32 (...): the smallest t_k = k / T whose
    sample meets an occupied voxel, inf when none does. Exact (equal to
    `any(swept_volume & occupancy)`) while every sample sphere's g lies in the grid, and
    conservative (never misses) otherwise; see `spheres_hit`.
    """
    dof = _n_dof(robot)
    q0, q1 = _broadcast(_check_q("q0", q0, dof), _check_q("q1", q1, dof))
    dist_field = _check_field(grid, dist_field)
    n = _resolve_n(robot, grid, q0, q1, n_samples)
    return _edge_collision(grid, dist_field, robot, q0, q1, n)


def _check_kappa(kappa_idx, kappa_valid):
    errors.check_shape_tail("kappa_idx", kappa_idx, (3,))
    k = np.shape(kappa_idx)[0]
    if np.ndim(kappa_idx) != 2 or tuple(np.shape(kappa_valid)) != (k,):
        raise ValueError(f"kappa_idx must be (K, 3) and kappa_valid (K,), got "
                         f"{np.shape(kappa_idx)} and {np.shape(kappa_valid)}")
    return jnp.asarray(kappa_idx, jnp.int32), jnp.asarray(kappa_valid, bool)


def swept_count(grid: VoxelGrid, robot, q0, q1, n_samples: int | None, kappa_idx,
                kappa_valid) -> jax.Array:
    """int32 (...): |kappa ∩ S(q0, q1)|, counted per kappa voxel against the T * S samples.

    kappa_idx: (K, 3) int32 voxel indices, kappa_valid: (K,) bool (vmap for several sets).
    Voxels outside the grid never count (S(e) holds only in-grid voxels). Cost K * T * S.
    """
    dof = _n_dof(robot)
    q0, q1 = _broadcast(_check_q("q0", q0, dof), _check_q("q1", q1, dof))
    kappa_idx, kappa_valid = _check_kappa(kappa_idx, kappa_valid)
    n = _resolve_n(robot, grid, q0, q1, n_samples)
    return _swept_count(grid, robot, q0, q1, n, kappa_idx, kappa_valid)


@functools.partial(jax.jit, static_argnames=("margin",))
def _count(grid, spheres, margin, kappa_idx, kappa_valid) -> jax.Array:
    g, reach2 = _reach(grid, spheres, margin)
    d = kappa_idx[:, None, :] - g[..., None, :, :]
    d2 = jnp.sum(jnp.square(d.astype(jnp.float32)), axis=-1)
    inside = jnp.any(d2 <= reach2[..., None, :], axis=-1)
    inside = inside & kappa_valid & grid.contains(kappa_idx)
    return jnp.sum(inside, axis=-1, dtype=jnp.int32)


def sphere_count(grid: VoxelGrid, spheres, margin: float, kappa_idx, kappa_valid) -> jax.Array:
    """int32 (...): valid kappa voxels (K, 3) inside the voxel set of spheres (..., S, 4)."""
    spheres = _check_spheres("spheres", spheres)
    kappa_idx, kappa_valid = _check_kappa(kappa_idx, kappa_valid)
    return _count(grid, spheres, float(margin), kappa_idx, kappa_valid)


def free_of_spheres(grid: VoxelGrid, edge_spheres, done, max_radius: float) -> jax.Array:
    """bool (X, Y, Z): voxels certified free by completed edges, from their sphere samples.

    edge_spheres: (E, T, S, 4) spheres at the samples t = k / T of each edge; done: (E,) bool,
    the edges that ran to their end. Each completed edge contributes its last two samples with
    the swept margin: a subset of its swept volume S(e), hence certainly free. (All of S(e)
    would certify more; the planner's own CHS count reads the same two samples.)
    """
    t = edge_spheres.shape[-3]
    margin = swept_margin(grid)

    def add(free, inputs):
        sph, ok = inputs
        stamp = sphere_voxels(grid, sph[max(t - 2, 0):].reshape(-1, 4), margin, max_radius)
        return free | (stamp & ok), None

    free, _ = jax.lax.scan(add, jnp.zeros(grid.shape, bool), (edge_spheres, done))
    return free


def certified_free(grid: VoxelGrid, robot, path, n_done, n_samples: int = 4) -> jax.Array:
    """bool (X, Y, Z): voxels that the first `n_done` edges of `path` (L, D) certify free.

    A backend-independent fact: whatever executed the path (simulator or real arm), an edge
    that completed without a detected contact swept free space. n_samples: samples per edge.
    """
    path = jnp.asarray(path, jnp.float32)
    q0, q1 = path[:-1], path[1:]
    spheres = _edge_spheres(robot, q0, q1, int(n_samples))
    done = jnp.arange(q0.shape[0]) < n_done
    return free_of_spheres(grid, spheres, done, _robot_max_radius(robot))
