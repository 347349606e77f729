"""The contracts between the stages: what each one takes and returns, by shape.

The loop (`blindjax.loop`) composes the stages; every stage package points down to this module
and to nothing beside it::

    stage     protocol (B scenes leading on every array)                    package
    plan      Task + CostData -> paths (the lattice planners)                blindjax.planning
    execute   Executor(paths, n_vertices, world, keys) -> Execution          blindjax.sim, .hardware
    localize  Localizer(execution, known_free, keys) -> ContactEstimate      blindjax.contact
    predict   Predictor(partial_maps, keys) -> estimates                     blindjax.occupancy

`Task` is what the planner knows of a batch of scenes. `Execution` holds only what a robot can
observe; what a simulation knows and a real arm does not (the true contact point, its link, the
first colliding link) sits in `Execution.truth`, which only evaluation, the paper's oracle
localizer and the `predictor=truth` bound read.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from blindjax.world import certified_free, distance_field

# --------------------------------------------------------------------------------------------
# plan: what the planner knows

@struct.dataclass(frozen=True)
class Task:
    """What the planner knows of B scenes (B leading on every array; the grid is shared).

    known_dist: (B, X, Y, Z) distance fields of the known occupancy (the cabinet's walls);
    unknown: (X, Y, Z) bool mask of the unknown region; q_start / q_goal: (B, 6). What the
    unknown region holds reaches only the execution backend, through its own world handle.
    """

    known_dist: jax.Array
    unknown: jax.Array
    q_start: jax.Array
    q_goal: jax.Array


_distance_fields = jax.jit(jax.vmap(distance_field, in_axes=(None, 0)))


def task_of(scenes, full_knowledge: bool = False) -> Task:
    """The Task of a batch of `blindjax.world.scenes.Scenes`: the distance fields of its known
    occupancy (computed on the device), its unknown region, start and goal.

    full_knowledge: take the true occupancy as known (the solvability filter's question: is
    there a path in G when every obstacle is known?).
    """
    occ = scenes.occupancy if full_knowledge else scenes.known_occupancy
    return Task(known_dist=_distance_fields(scenes.grid, jnp.asarray(occ)),
                unknown=jnp.asarray(scenes.unknown_mask()),
                q_start=jnp.asarray(scenes.q_start, jnp.float32),
                q_goal=jnp.asarray(scenes.q_goal, jnp.float32))


# --------------------------------------------------------------------------------------------
# execute: what a backend returns


@struct.dataclass(frozen=True)
class ExecutionTruth:
    """Ground truth of one execution (simulators only; a real arm leaves it at its defaults).

    contact_point: (3,) true contact point on the robot's surface. contact_link: int32 link of
    that point. first_link: int32 most proximal link in true contact (99 without contact).
    detection_delay_s: float32 first true touch to detection (s; physics backends only, -1
    where unknown or without contact).
    """

    contact_point: jax.Array
    contact_link: jax.Array
    first_link: jax.Array
    detection_delay_s: jax.Array = -1.0

    @classmethod
    def unknown(cls) -> ExecutionTruth:
        """What a real arm knows of the truth: nothing (the defaults above)."""
        return cls(contact_point=jnp.zeros(3, jnp.float32), contact_link=jnp.int32(-1),
                   first_link=jnp.int32(99))


@struct.dataclass(frozen=True)
class JointSignals:
    """The joint-signal window that ended at the stop (W samples; W = 0 where a backend has
    no signals, as the geometric one).

    t: (W,) seconds. q, qd: (W, 6) joint positions and velocities. tau: (W, 6) the torque-like
    signal the observer reads. residual: (W, 6) the momentum observer's residual.
    """

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    tau: jax.Array
    residual: jax.Array

    @classmethod
    def empty(cls, dof: int = 6) -> JointSignals:
        z = jnp.zeros((0, dof), jnp.float32)
        return cls(t=jnp.zeros((0,), jnp.float32), q=z, qd=z, tau=z, residual=z)

    @classmethod
    def of_samples(cls, t, q, qd, tau, residual) -> JointSignals:
        """Recorded samples (W,), (W, 6) ... as float32 signals, t from the window's first
        sample; `empty` for W = 0."""
        if len(t) == 0:
            return cls.empty()
        f32 = lambda x: jnp.asarray(np.asarray(x), jnp.float32)  # noqa: E731
        t = np.asarray(t, np.float64)
        return cls(t=f32(t - t[0]), q=f32(q), qd=f32(qd), tau=f32(tau), residual=f32(residual))


@struct.dataclass(frozen=True)
class Execution:
    """Outcome of executing one path (a batch adds a leading axis B to every array).

    reached: bool, the whole path ran. contact: bool, a contact stopped it.
    n_done: int32 edges completed. failed_edge: int32 index of the stopped edge (-1: none).
    q_col: (D,) where the robot was when the contact was detected.
    q_end: (D,) where it stands afterwards (the stopped edge's start after retracting).
    exec_s: execution time (simulated or measured). path_length: joint-space length moved
      (out and back). free: (X, Y, Z) bool voxels certified free by the completed edges
      (`blindjax.world.certified_free`). signals: `JointSignals` before the stop.
    truth: `ExecutionTruth`, for evaluation only.
    """

    reached: jax.Array
    contact: jax.Array
    n_done: jax.Array
    failed_edge: jax.Array
    q_col: jax.Array
    q_end: jax.Array
    exec_s: jax.Array
    path_length: jax.Array
    free: jax.Array
    signals: JointSignals
    truth: ExecutionTruth


def observed_execution(grid, robot, path, *, contact: bool, n_done: int, failed_edge: int, q_col,
                       q_end, exec_s: float, path_length: float,
                       signals: JointSignals) -> Execution:
    """One scene's Execution from what a real (or replayed) arm observed: the free space its
    completed edges of `path` (L, D) certify, and no truth."""
    f32 = lambda x: jnp.asarray(np.asarray(x), jnp.float32)  # noqa: E731
    free = certified_free(grid, robot, path, n_done) if len(path) > 1 else \
        jnp.zeros(grid.shape, bool)
    return Execution(
        reached=jnp.bool_(not contact), contact=jnp.bool_(contact), n_done=jnp.int32(n_done),
        failed_edge=jnp.int32(failed_edge), q_col=f32(q_col), q_end=f32(q_end),
        exec_s=jnp.float32(exec_s), path_length=jnp.float32(path_length), free=free,
        signals=signals, truth=ExecutionTruth.unknown())


class Executor(Protocol):
    """A backend's execution operator M(q, π), batched: B leading on every input and output.

    Each backend applies its own jit/vmap (a simulator vmaps over scenes; a real arm runs one
    scene at a time). `world` is the backend's own view of the scenes (`world_of`), kept apart
    from what the planner knows. iteration_overhead_s: time the loop adds to each
    plan–execute iteration's execution beyond what the record says (a timing model's fixed
    cost, e.g. the geometric backend's `timing: paper`; 0 where the record holds it all).
    records_signals: whether `Execution.signals` holds joint signals (W > 0); a localizer with
    `needs_signals` (the particle filter) is refused at once without them.
    """

    name: str
    iteration_overhead_s: float
    records_signals: bool

    def world_of(self, scenes) -> Any:
        """What this backend needs about a batch of `blindjax.world.scenes.Scenes`."""

    def __call__(self, paths: jax.Array, n_vertices: jax.Array, world: Any,
                 keys: jax.Array) -> Execution:
        """paths (B, L, D) configurations, n_vertices (B,) int32 valid vertices of each path,
        keys (B,) PRNG keys -> Execution with B leading."""


# --------------------------------------------------------------------------------------------
# localize: where a contact is believed to be


@struct.dataclass(frozen=True)
class ContactEstimate:
    """Where a contact is believed to be (a batch adds a leading axis B).

    point: (3,) estimated contact point on the robot's surface (world frame). link: int32
    link of that point. normal: (3,) outward surface normal there. first_link: int32 the most
    proximal link believed in contact (CHS hypotheses span first_link .. 6). valid: bool,
    an estimate exists (False where the execution had no contact).
    """

    point: jax.Array
    link: jax.Array
    normal: jax.Array
    first_link: jax.Array
    valid: jax.Array


class Localizer(Protocol):
    """Batched contact localization: B leading on every input and output."""

    name: str

    def __call__(self, execution: Execution, known_free: jax.Array,
                 keys: jax.Array) -> ContactEstimate:
        """execution: the backend's record (B, ...); known_free: (B, X, Y, Z) bool voxels
        known free before this execution; keys: (B,) PRNG keys -> ContactEstimate (B, ...)."""


# --------------------------------------------------------------------------------------------
# predict: occupancy estimates of the unknown region


class Predictor(Protocol):
    """Batched occupancy prediction over the unknown region (B leading).

    name: the registered name. informative: True when the estimate carries knowledge beyond
    the partial map (a learned model); the occupancy penalty β of CHS and CMAX applies only
    then (`blindjax.planning.costs.CostConfig.uses_occupancy`). Optional `running_only`
    (default False): the loop hands it only the scenes still running, gathered into a batch
    of a power-of-two size (`blindjax.loop.running_lanes`); for a predictor whose cost grows
    with the scenes it is given (the diffusion sampler), not one a single cheap pass serves.
    """

    name: str
    informative: bool

    def __call__(self, partial_maps: jax.Array, keys: jax.Array) -> jax.Array:
        """partial_maps (B, X', Y', Z') float32, keys (B,) PRNG keys -> (B, X', Y', Z')
        estimates in [0, 1]."""


__all__ = ["ContactEstimate", "Execution", "ExecutionTruth", "Executor", "JointSignals",
           "Localizer", "Predictor", "Task", "observed_execution", "task_of"]
