"""The paper's geometric execution operator M(q, π), batched over scenes (`backend=geometric`).

Edges run in order. On the first edge whose swept volume meets the true occupancy the robot
stops at the first-contact configuration q_col (found on a finer sampling of that edge), the
contact is reported, and the robot retracts to the edge's start. Every completed edge certifies
its swept volume as free. Collisions use the world module's voxelization rule, so the simulator
and the planner agree on what "in collision" means. The backend's world is the distance field
of each scene's true occupancy; the contact estimate is left to a localizer
(`blindjax.contact`), which the paper's simulation feeds with the true contact point.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

import blindjax.robot as robot_lib
from blindjax.contracts import Execution, ExecutionTruth, JointSignals
from blindjax.errors import config_error
from blindjax.robot import params
from blindjax.world import VoxelGrid, distance_field, free_of_spheres, spheres_hit, swept_margin

FINE_SAMPLES = 32  # q_col within 1/32 of an edge: well under a voxel of travel


TIMINGS = ("physical", "paper")
PAPER_ITERATION_S = 29.3
"""The paper's execution time per plan–execute iteration: the mean of Exec / Num Iter. over
the six predictor-free rows of its Table I (31.1, 31.1, 30.5 s pipes; 28.9, 27.4, 27.0 s
shelf for CHS, CMAX, Ŵ), each within 8 % of it. The paper's per-iteration times barely depend on
how far the arm moved (CMAX moves about a third of CHS's distance per iteration at the same
time), so the fit is a constant per iteration, not a speed."""


@dataclasses.dataclass(frozen=True)
class GeometricConfig:
    """Simulated robot timing (conf/backend/geometric.yaml gives the reasons).

    timing: `physical`, the time of the motion itself: a cautious trapezoidal profile
      (joint_speed rad/s, joint_accel rad/s^2) over the joint-space length of each executed
      segment, plus settle_s per contact (detection, stop, retract settling); or `paper`, a
      constant paper_iteration_s per plan–execute iteration, so that Exec (s) and Total (s)
      compare with the paper's Table I (`PAPER_ITERATION_S` gives the fit).
    n_samples: collision samples per edge.
    """

    joint_speed: float = params.JOINT_SPEED
    joint_accel: float = params.JOINT_ACCEL
    settle_s: float = 1.0
    n_samples: int = 4
    timing: str = "physical"
    paper_iteration_s: float = PAPER_ITERATION_S

    def __post_init__(self):
        for name in ("joint_speed", "joint_accel"):
            if not getattr(self, name) > 0:
                raise config_error(name, getattr(self, name), "> 0")
        if not self.settle_s >= 0:
            raise config_error("settle_s", self.settle_s, ">= 0")
        if self.n_samples < 2:
            raise config_error("n_samples", self.n_samples, ">= 2")
        if self.timing not in TIMINGS:
            raise config_error("timing", self.timing, f"one of {', '.join(TIMINGS)}")
        if not self.paper_iteration_s >= 0:
            raise config_error("paper_iteration_s", self.paper_iteration_s, ">= 0")


@struct.dataclass(frozen=True)
class GeometricWorld:
    """The geometric backend's view of B scenes: true_dist (B, X, Y, Z), the distance field
    of each scene's true occupancy."""

    true_dist: jax.Array


def trapezoid_time(length, speed, accel):
    """Duration of a rest-to-rest trapezoidal (or triangular) profile over `length`."""
    full = length / speed + speed / accel
    short = 2.0 * jnp.sqrt(jnp.maximum(length, 0.0) / accel)
    return jnp.where(length >= speed * speed / accel, full, short)


def _samples(q0, q1, n):
    t = jnp.arange(1, n + 1, dtype=jnp.float32) / n
    return (1.0 - t[:, None]) * q0 + t[:, None] * q1, t


def make_execute_one(grid: VoxelGrid, robot: robot_lib.Robot, config: GeometricConfig):
    """`execute(path (L, D), n_vertices, true_dist (X,Y,Z)) -> Execution` for one scene."""
    margin = swept_margin(grid)
    max_radius = float(jnp.max(robot.sphere_radius))
    n = config.n_samples

    def execute(path, n_vertices, true_dist):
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

        # The true contact point: the surface sample nearest the obstacle at q_col.
        pts, _ = robot_lib.surface_points(robot, q_col)  # (P, 3)
        idx = grid.clip(grid.world_to_index(pts))
        clearance = true_dist[idx[:, 0], idx[:, 1], idx[:, 2]]
        clearance += jnp.linalg.norm(pts - grid.index_to_world(idx), axis=-1)
        i_true = jnp.argmin(clearance)

        seg = jnp.linalg.norm(q1 - q0, axis=-1)
        done_len = jnp.sum(jnp.where(jnp.arange(n_edges) < n_done, seg, 0.0))
        out_len = done_len + jnp.where(contact, frac * seg[e], 0.0)
        back_len = jnp.where(contact, frac * seg[e], 0.0)
        exec_s = trapezoid_time(out_len, config.joint_speed, config.joint_accel)
        exec_s += jnp.where(contact, trapezoid_time(back_len, config.joint_speed,
                                                    config.joint_accel) + config.settle_s, 0.0)
        if config.timing == "paper":  # the constant comes per iteration (iteration_overhead_s)
            exec_s = jnp.zeros_like(exec_s)

        free = free_of_spheres(grid, spheres, jnp.arange(n_edges) < n_done, max_radius)
        q_end = jnp.where(contact, q0[e], path[jnp.maximum(n_vertices - 1, 0)])
        truth = ExecutionTruth(contact_point=pts[i_true],
                               contact_link=robot.surface_link[i_true].astype(jnp.int32),
                               first_link=first_link)
        return Execution(
            reached=~contact, contact=contact, n_done=n_done,
            failed_edge=failed.astype(jnp.int32), q_col=q_col, q_end=q_end, exec_s=exec_s,
            path_length=out_len + back_len, free=free, signals=JointSignals.empty(path.shape[-1]),
            truth=truth)

    return execute


_distance_fields = jax.jit(jax.vmap(distance_field, in_axes=(None, 0)))


class GeometricBackend:
    """`backend=geometric`: the swept-volume test against each scene's true occupancy."""

    name = "geometric"

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot,
                 config: GeometricConfig = GeometricConfig()):
        self.grid, self.robot, self.config = grid, robot, config
        self.iteration_overhead_s = config.paper_iteration_s if config.timing == "paper" else 0.0
        self.records_signals = False
        one = make_execute_one(grid, robot, config)
        self._execute = jax.jit(jax.vmap(one))

    def world_of(self, scenes) -> GeometricWorld:
        return GeometricWorld(true_dist=_distance_fields(scenes.grid,
                                                         jnp.asarray(scenes.occupancy)))

    def __call__(self, paths, n_vertices, world: GeometricWorld, keys) -> Execution:
        del keys  # the geometric backend is deterministic
        return self._execute(paths, n_vertices, world.true_dist)
