"""The paper's geometric execution operator M(q, π), batched over scenes.

Edges run in order. On the first edge whose swept volume meets the true occupancy the robot
stops at the first-contact configuration q_col (found on a finer sampling of that edge), the
contact is reported, and the robot retracts to the edge's start. Every completed edge certifies
its swept volume as free. Collisions use the world module's voxelization rule, so the simulator
and the planner agree on what "in collision" means.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

import blindjax.robot as robot_lib
from blindjax.world import VoxelGrid, sphere_voxels, spheres_hit, swept_margin

FINE_SAMPLES = 32  # q_col within 1/32 of an edge: well under a voxel of travel


@dataclasses.dataclass(frozen=True)
class ExecutionConfig:
    """Simulated robot timing and contact noise (defaults in conf/backend/geometric.yaml).

    joint_speed (rad/s) and joint_accel (rad/s^2): a cautious trapezoidal profile over the
    joint-space length of each executed segment; settle_s: pause per contact (detection,
    stop, retract settling); contact_noise_m: std of the simulated contact estimate per axis.
    """

    joint_speed: float = 0.3
    joint_accel: float = 1.0
    settle_s: float = 1.0
    contact_noise_m: float = 0.03
    n_samples: int = 4

    def __post_init__(self):
        for name in ("joint_speed", "joint_accel"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.settle_s < 0 or self.contact_noise_m < 0:
            raise ValueError("settle_s and contact_noise_m must be >= 0")


@struct.dataclass(frozen=True)
class Execution:
    """Outcome of executing one path (add a leading axis for a batch).

    reached: bool, the whole path ran. contact: bool. n_done: int32 edges completed.
    q_end: (D,) where the robot stands afterwards (the colliding edge's start after retracting).
    failed_edge: int32 index of the colliding edge (-1 if none). q_col: (D,) first contact.
    contact_point, estimate_point: (3,) true and estimated (noisy, projected) contact points.
    contact_link, estimate_link, first_link: int32 links of the true point, of the estimate, and
      the most proximal link in contact (CHS hypotheses span first_link .. 6).
    exec_s: simulated execution time. path_length: joint-space length moved (out and back).
    free: (X, Y, Z) bool voxels certified free by the completed edges.
    """

    reached: jax.Array
    contact: jax.Array
    n_done: jax.Array
    q_end: jax.Array
    failed_edge: jax.Array
    q_col: jax.Array
    contact_point: jax.Array
    estimate_point: jax.Array
    contact_link: jax.Array
    estimate_link: jax.Array
    first_link: jax.Array
    exec_s: jax.Array
    path_length: jax.Array
    free: jax.Array


def trapezoid_time(length, speed, accel):
    """Duration of a rest-to-rest trapezoidal (or triangular) profile over `length`."""
    full = length / speed + speed / accel
    short = 2.0 * jnp.sqrt(jnp.maximum(length, 0.0) / accel)
    return jnp.where(length >= speed * speed / accel, full, short)


def _samples(q0, q1, n):
    t = jnp.arange(1, n + 1, dtype=jnp.float32) / n
    return (1.0 - t[:, None]) * q0 + t[:, None] * q1, t


def make_executor(grid: VoxelGrid, robot: robot_lib.Robot, config: ExecutionConfig):
    """`execute(path (L, D), n_vertices, true_dist (X,Y,Z), key) -> Execution` for one scene."""
    margin = swept_margin(grid)
    max_radius = float(jnp.max(robot.sphere_radius))
    n = config.n_samples

    def execute(path, n_vertices, true_dist, key):
        n_edges = path.shape[0] - 1
        q0, q1 = path[:-1], path[1:]
        qs = jax.vmap(lambda a, b: _samples(a, b, n)[0])(q0, q1)  # (E, T, D)
        spheres = robot_lib.link_spheres(robot, qs)  # (E, T, S, 4)
        hit = jnp.any(spheres_hit(grid, true_dist, spheres.reshape(n_edges, -1, 4), margin), -1)
        valid = jnp.arange(n_edges) < n_vertices - 1
        hit &= valid
        contact = jnp.any(hit)
        failed = jnp.where(contact, jnp.argmax(hit), -1)
        n_done = jnp.where(contact, failed, n_vertices - 1).astype(jnp.int32)
        e = jnp.maximum(failed, 0)

        fine, t = _samples(q0[e], q1[e], FINE_SAMPLES)
        fine_sph = robot_lib.link_spheres(robot, fine)  # (F, S, 4)
        fine_hit = spheres_hit(grid, true_dist, fine_sph, margin)  # (F, S)
        k = jnp.argmax(jnp.any(fine_hit, -1))
        frac = t[k]
        q_col = fine[k]
        first_link = jnp.min(jnp.where(fine_hit[k], robot.sphere_link, 99)).astype(jnp.int32)

        pts, _ = robot_lib.surface_points(robot, q_col)  # (P, 3)
        idx = grid.clip(grid.world_to_index(pts))
        clearance = true_dist[idx[:, 0], idx[:, 1], idx[:, 2]]
        clearance += jnp.linalg.norm(pts - grid.index_to_world(idx), axis=-1)
        i_true = jnp.argmin(clearance)
        noisy = pts[i_true] + config.contact_noise_m * jax.random.normal(key, (3,))
        i_est = jnp.argmin(jnp.sum(jnp.square(pts - noisy), axis=-1))

        seg = jnp.linalg.norm(q1 - q0, axis=-1)
        done_len = jnp.sum(jnp.where(jnp.arange(n_edges) < n_done, seg, 0.0))
        out_len = done_len + jnp.where(contact, frac * seg[e], 0.0)
        back_len = jnp.where(contact, frac * seg[e], 0.0)
        exec_s = trapezoid_time(out_len, config.joint_speed, config.joint_accel)
        exec_s += jnp.where(contact, trapezoid_time(back_len, config.joint_speed,
                                                    config.joint_accel) + config.settle_s, 0.0)

        # Free space from the completed edges: their last two samples with the swept margin
        # (a subset of S(e), hence certainly free).
        done_mask = jnp.arange(n_edges) < n_done

        def add_free(free, inputs):
            sph, ok = inputs
            stamp = sphere_voxels(grid, sph[n - 2:].reshape(-1, 4), margin, max_radius)
            return free | (stamp & ok), None

        free, _ = jax.lax.scan(add_free, jnp.zeros(grid.shape, bool), (spheres, done_mask))
        q_end = jnp.where(contact, q0[e], path[jnp.maximum(n_vertices - 1, 0)])
        return Execution(
            reached=~contact, contact=contact, n_done=n_done, q_end=q_end,
            failed_edge=failed.astype(jnp.int32), q_col=q_col,
            contact_point=pts[i_true], estimate_point=pts[i_est],
            contact_link=robot.surface_link[i_true], estimate_link=robot.surface_link[i_est],
            first_link=first_link, exec_s=exec_s, path_length=out_len + back_len, free=free)

    return execute
