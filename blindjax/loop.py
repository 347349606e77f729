"""The plan–execute loop (the paper's equation 1) over a batch of scenes.

plan → execute → localize → update → predict → replan, until the goal is reached, the iteration
limit passes, or planning fails or times out. Every stage is a batched pure function; this module
only composes them and keeps the per-scene bookkeeping. Finished scenes are masked: they keep
their state and stop accruing time.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

import blindjax.robot as robot_lib
from blindjax.planning import chs, costs, search
from blindjax.planning.lattice import Lattice
from blindjax.sim.geometric import ExecutionConfig, make_executor
from blindjax.world import VoxelGrid, distance_field, lever_arms

FAILURES = ("", "max_iters", "plan_timeout", "no_path", "error")
Predictor = Callable[[jax.Array], jax.Array]  # partial maps (B, X', Y', Z') -> estimates


def no_predictor(partial_maps: jax.Array) -> jax.Array:
    """`predictor=none`: the partial map itself is the occupancy estimate."""
    return partial_maps


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """Static settings of the loop (defaults are the paper's setup; see conf/).

    resolution: (6,) lattice step per joint (rad); None = `default_resolution(robot, grid)`.
    """

    max_iters: int = 20
    plan_timeout_s: float = 5.0
    eps: float = 2.0
    pop_batch: int = 64
    capacity: int = 2 ** 16
    path_max: int = 512
    n_kappa: int = 20
    kappa_capacity: int = 128
    resolution: tuple[float, ...] | None = None
    cost: costs.CostConfig = costs.CostConfig()
    execution: ExecutionConfig = ExecutionConfig()

    def __post_init__(self):
        if self.max_iters < 1:
            raise ValueError(f"max_iters must be >= 1, got {self.max_iters}")
        if not self.plan_timeout_s > 0:
            raise ValueError(f"plan_timeout_s must be positive, got {self.plan_timeout_s}")
        if self.eps < 1:
            raise ValueError(f"eps must be >= 1, got {self.eps}")
        if self.resolution is not None and (len(self.resolution) != 6 or min(self.resolution) <= 0):
            raise ValueError(f"resolution must be 6 positive floats, got {self.resolution}")


def default_resolution(robot: robot_lib.Robot, grid: VoxelGrid) -> np.ndarray:
    """Per-joint steps that move the robot's fastest point about a voxel (capped at 0.3 rad).

    The lever-arm bound of joint j (the farthest any sphere can be from its axis) times the step
    is the worst-case travel; we take 1.6 voxels of worst case (about one voxel in the reaching
    poses, where the arm is not stretched) and at least 0.02 rad.
    """
    arm = lever_arms(robot).max(axis=1)
    res = 1.6 * grid.voxel_size / np.maximum(arm, 1e-9)
    return np.clip(res, 0.02, 0.3)


@struct.dataclass(frozen=True)
class Task:
    """The scenes a loop runs (B leading on every array; the grid is shared).

    true_dist / known_dist: (B, X, Y, Z) distance fields of the ground truth and of the known
    occupancy; unknown: (X, Y, Z) bool mask of the unknown region; q_start / q_goal: (B, 6).
    """

    true_dist: jax.Array
    known_dist: jax.Array
    unknown: jax.Array
    q_start: jax.Array
    q_goal: jax.Array


_distance_fields = jax.jit(jax.vmap(distance_field, in_axes=(None, 0)))


def task_of(scenes) -> Task:
    """The Task of a batch of `blindjax.world.scenes.Scenes`: the distance fields of its true
    and known occupancy (computed on the device), its unknown region, start and goal."""
    return Task(true_dist=_distance_fields(scenes.grid, jnp.asarray(scenes.occupancy)),
                known_dist=_distance_fields(scenes.grid, jnp.asarray(scenes.known_occupancy)),
                unknown=jnp.asarray(scenes.unknown_mask()),
                q_start=jnp.asarray(scenes.q_start, jnp.float32),
                q_goal=jnp.asarray(scenes.q_goal, jnp.float32))


@struct.dataclass(frozen=True)
class Belief:
    """Per-scene belief and bookkeeping (B leading on every array).

    z: (B, 6) int32 current vertex (lattice with vertex 0 at q_goal). free / contact: (B,X,Y,Z)
    known-free voxels and voxels at estimated contacts. data: CostData (B, ...). n_kappa and
    n_invalid: (B,) int32 slots used. estimate: (B, X, Y, Z) float32 Ŵ over the grid.
    """

    z: jax.Array
    free: jax.Array
    contact: jax.Array
    data: costs.CostData
    n_kappa: jax.Array
    n_invalid: jax.Array
    estimate: jax.Array


def _z_of(q, q_goal, res):
    return jnp.round((q - q_goal) / res).astype(jnp.int32)


def _action_of(dz):
    """Lattice action of a unit step dz (6,): 2j for +1 on joint j, 2j + 1 for -1."""
    j = jnp.argmax(jnp.abs(dz))
    return (2 * j + (dz[j] < 0)).astype(jnp.int32)


def partial_map(free, contact, unknown):
    """Ŵ before prediction: 0.5 unknown, 0 known-free, 1 at estimated contacts (unknown region;
    0 elsewhere, where the world is known). A voxel swept free after a contact was marked in it
    is free: a completed sweep is certain, a contact estimate is not."""
    w = jnp.where(contact, 1.0, 0.5)
    w = jnp.where(free, 0.0, w)
    return jnp.where(unknown, w, 0.0).astype(jnp.float32)


def contact_voxel(grid: VoxelGrid, robot: robot_lib.Robot, q_col, estimate_point, region):
    """The voxel that a contact estimate marks occupied: of the robot's voxels at q_col inside
    `region` (unknown and not known-free), the one nearest the estimated point; and whether
    there is one.

    The estimate lies on the robot's surface, 3 cm off on average, and the robot's voxel sets
    reach about a voxel beyond its surface: the estimate's own voxel is then usually one the
    robot also covers where it retracted to, and marking it would prune every edge leaving the
    robot's configuration. The obstacle that stopped the robot lies in what it newly covered at
    q_col, which excludes everything already swept free (the retract configuration included).
    """
    mask = chs.hypothesis_voxels(grid, robot, q_col, 0, region)
    d2 = jnp.sum(jnp.square(grid.centers() - estimate_point), axis=-1)
    flat = jnp.argmin(jnp.where(mask, d2, jnp.inf).reshape(-1))
    idx = jnp.stack(jnp.unravel_index(flat, grid.shape)).astype(jnp.int32)
    return idx, jnp.any(mask)


def scene_mesh(devices=None) -> Mesh:
    """A 1-D mesh (axis "scene") over `devices` (default: every local device)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("scene_mesh needs at least one device")
    return Mesh(np.asarray(devices), ("scene",))


def shard_scenes(tree, mesh: Mesh | None):
    """Place every array of `tree` with its leading (scene) axis split across `mesh`.

    The jitted stages then run each device's scenes where they lie (XLA partitions the vmapped
    batch axis); per-scene results do not depend on the placement. None = leave as is.
    """
    if mesh is None:
        return tree
    spec = NamedSharding(mesh, PartitionSpec("scene"))
    return jax.tree.map(lambda x: jax.device_put(x, spec), tree)


def _pad_scenes(tree, n: int):
    """Repeat the last scene so that the leading axis has length n."""
    return jax.tree.map(
        lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], n - x.shape[0], axis=0)]), tree)


class Loop:
    """Builds the jitted stages for one grid, robot and configuration, then runs batches."""

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot, config: LoopConfig,
                 unknown_offset: tuple[int, int, int], unknown_shape: tuple[int, int, int],
                 predictor: Predictor = no_predictor, mesh: Mesh | None = None):
        """mesh: split the scenes of each batch across its devices (`scene_mesh()`); batches
        are padded to a multiple of the device count. None = the default device only."""
        self.grid, self.robot, self.config = grid, robot, config
        self.mesh = mesh
        self.offset, self.shape = tuple(unknown_offset), tuple(unknown_shape)
        self.predictor = predictor
        res = config.resolution or default_resolution(robot, grid)
        self.resolution = np.asarray(res, np.float64)
        self.edge_cost = costs.make_edge_cost(grid, robot, config.cost)
        self.heuristic = costs.make_heuristic(self.resolution)
        self._execute = jax.jit(jax.vmap(make_executor(grid, robot, config.execution)))
        self._update = jax.jit(jax.vmap(self._update_one))
        self._levels = jax.jit(jax.vmap(
            lambda w: costs.level_distance_fields(grid, w, distance_field)))
        self.uses_estimate = config.cost.beta > 0 or config.cost.planner == "wunknown"

    # -- stages ---------------------------------------------------------------------------
    def init_belief(self, task: Task) -> Belief:
        """The belief before any contact (split across the mesh like a `place`d task)."""
        b = task.q_start.shape[0]
        data = costs.empty_cost_data(self.grid, self.config.n_kappa, self.config.kappa_capacity,
                                     self.config.max_iters + 1)
        data = jax.tree.map(lambda x: jnp.broadcast_to(x, (b,) + x.shape), data)
        data = data.replace(known_dist=task.known_dist)
        zeros = jnp.zeros((b,) + self.grid.shape, bool)
        res = jnp.asarray(self.resolution, jnp.float32)
        z = jax.vmap(_z_of, in_axes=(0, 0, None))(task.q_start, task.q_goal, res)
        belief = Belief(z=z, free=zeros, contact=zeros, data=data,
                        n_kappa=jnp.zeros((b,), jnp.int32), n_invalid=jnp.zeros((b,), jnp.int32),
                        estimate=jnp.zeros((b,) + self.grid.shape, jnp.float32))
        return shard_scenes(belief, self.mesh)

    def predict(self, belief: Belief, unknown) -> Belief:
        """Ŵ = predictor(partial map) inside the unknown region."""
        w = jax.vmap(partial_map, in_axes=(0, 0, None))(belief.free, belief.contact, unknown)
        (x0, y0, z0), (nx, ny, nz) = self.offset, self.shape
        crop = w[:, x0:x0 + nx, y0:y0 + ny, z0:z0 + nz]
        pred = self.predictor(crop)
        if pred.shape != crop.shape:
            raise ValueError(f"predictor returned shape {pred.shape}, expected {crop.shape}")
        w = w.at[:, x0:x0 + nx, y0:y0 + ny, z0:z0 + nz].set(pred)
        data = belief.data
        if self.uses_estimate:
            data = data.replace(level_dist=self._levels(w))
        return belief.replace(estimate=w, data=data)

    def lattices(self, task: Task, belief: Belief) -> tuple[Lattice, np.ndarray]:
        """Search lattices with vertex 0 at each scene's current vertex, and the goal's z."""
        res = self.resolution
        q_goal = np.asarray(task.q_goal, np.float64)
        z = np.asarray(belief.z)
        q_cur = q_goal + z * res
        lo, hi = np.asarray(self.robot.q_min), np.asarray(self.robot.q_max)
        lats = [Lattice.from_limits(q, res, lo, hi) for q in q_cur]
        lattice = jax.tree.map(lambda *x: jnp.stack(x), *lats)
        return shard_scenes(lattice, self.mesh), -z

    def plan(self, task: Task, belief: Belief, active: np.ndarray):
        lattice, z_goal = self.lattices(task, belief)
        # Only the hypothesis slots and voxel slots in use are searched against (powers of two
        # of them, so that few variants compile).
        used = int(np.max(np.asarray(belief.n_kappa)[active], initial=0))
        h = 0 if used == 0 else min(1 << (used - 1).bit_length(), self.config.n_kappa)
        data = chs.pack_sets(belief.data.replace(z_offset=belief.z), h)
        return search.plan(
            lattice, self.edge_cost, data, z_goal, eps=self.config.eps,
            heuristic_fn=self.heuristic, pop_batch=self.config.pop_batch, capacity=self.config.capacity,
            timeout_s=self.config.plan_timeout_s, path_max=self.config.path_max)

    def paths(self, task: Task, belief: Belief, result: search.PlanResult):
        """Lattice paths -> configurations (B, L, 6) and vertex counts, the goal appended."""
        res = jnp.asarray(self.resolution, jnp.float32)
        q_cur = task.q_goal + belief.z * res
        q = q_cur[:, None, :] + result.path.astype(jnp.float32) * res
        return q, result.path_len

    def _update_one(self, belief_one, ex, path_z, key, active, unknown):
        """Fold one execution into one scene's belief (masked by `active`)."""
        b = belief_one
        free = b.free | (ex.free & unknown)
        e = jnp.maximum(ex.failed_edge, 0)
        z_from_rel = path_z[e]
        z_abs = z_from_rel + b.z
        action = _action_of(path_z[e + 1] - path_z[e])
        contact_now = ex.contact & active
        data = b.data
        data = jax.lax.cond(
            contact_now,
            lambda d: chs.add_invalid_edge(d, jnp.minimum(b.n_invalid, d.invalid_z.shape[0] - 1),
                                           z_abs, action),
            lambda d: d, data)
        mask = chs.hypothesis_voxels(self.grid, self.robot, ex.q_col, ex.first_link,
                                     unknown & ~free)
        slot = jnp.minimum(b.n_kappa, data.kappa_idx.shape[0] - 1)
        data = jax.lax.cond(contact_now & (self.config.cost.planner == "chs"),
                            lambda d: chs.add_hypothesis(d, slot, mask, key), lambda d: d, data)
        data = chs.subtract_free(data, free)
        est_idx, has_voxel = contact_voxel(self.grid, self.robot, ex.q_col, ex.estimate_point,
                                           unknown & ~free)
        contact = b.contact.at[est_idx[0], est_idx[1], est_idx[2]].max(contact_now & has_voxel)
        contact &= unknown
        z_new = jnp.where(active, _z_of_path(path_z, ex) + b.z, b.z)
        new = b.replace(
            z=z_new, free=jnp.where(active, free, b.free), contact=contact, data=data,
            n_kappa=b.n_kappa + (contact_now & (self.config.cost.planner == "chs")),
            n_invalid=b.n_invalid + contact_now)
        return new

    # -- the loop -------------------------------------------------------------------------
    def run(self, task: Task, seeds: np.ndarray,
            progress: Callable[[int, dict], None] | None = None, return_belief: bool = False):
        """Run the loop on B scenes; returns a dict of per-scene metric arrays (numpy), and the
        final Belief too when return_belief is set.

        progress(iteration, stats) is called after every iteration; stats: `active` (scenes
        that entered it), `plan_s` (the batched plan's wall time), `plan_failed` (scenes whose
        search timed out, filled its table or proved no path) and `iter_s` (its wall time).
        """
        b_in = task.q_start.shape[0]
        task = self.place(task)
        b = task.q_start.shape[0]
        seeds = np.concatenate([seeds, np.repeat(seeds[-1:], b - b_in)])
        m, belief = self._run(task, seeds, progress)
        m = {k: v[:b_in] for k, v in m.items()}
        belief = jax.tree.map(lambda x: x[:b_in], belief)
        return (m, belief) if return_belief else m

    def place(self, task: Task) -> Task:
        """The task padded to a multiple of the mesh's devices (repeating its last scene) and
        split across them; unchanged without a mesh."""
        if self.mesh is None:
            return task
        n_dev = self.mesh.devices.size
        b = task.q_start.shape[0]
        fields = {k: getattr(task, k) for k in ("true_dist", "known_dist", "q_start", "q_goal")}
        fields = _pad_scenes(fields, -(-b // n_dev) * n_dev)
        return task.replace(**shard_scenes(fields, self.mesh))

    def _run(self, task: Task, seeds: np.ndarray, progress):
        cfg = self.config
        b = task.q_start.shape[0]
        belief = self.init_belief(task)
        unknown = task.unknown
        m = {k: np.zeros(b) for k in ("plan_s", "exec_s", "pred_s", "path_length")}
        m.update(num_iters=np.zeros(b, np.int32), num_contacts=np.zeros(b, np.int32),
                 expansions=np.zeros(b, np.int64), success=np.zeros(b, bool))
        failure = np.array([""] * b, dtype=object)
        active = np.ones(b, bool)
        keys = shard_scenes(jax.vmap(jax.random.key)(jnp.asarray(seeds, jnp.uint32)), self.mesh)

        # Move from q_start to the nearest lattice vertex first (a sub-step motion in known
        # free space outside the cabinet).
        res = jnp.asarray(self.resolution, jnp.float32)
        snap = task.q_goal + belief.z * res
        path = jnp.stack([task.q_start, snap], axis=1)
        pad = jnp.repeat(snap[:, None], cfg.path_max - 1, axis=1)
        ex = self._execute(jnp.concatenate([path, pad], 1), jnp.full((b,), 2, jnp.int32),
                           task.true_dist, jax.vmap(lambda k: jax.random.fold_in(k, 10_000))(keys))
        m["exec_s"] += np.asarray(ex.exec_s)
        m["path_length"] += np.asarray(ex.path_length)
        bad_snap = np.asarray(ex.contact)
        failure[bad_snap] = "error"
        active &= ~bad_snap

        for it in range(cfg.max_iters):
            if not active.any():
                break
            t = t_iter = time.perf_counter()
            n_active = int(active.sum())
            belief = self.predict(belief, unknown)
            jax.block_until_ready(belief.estimate)
            dt = time.perf_counter() - t
            if self.predictor is not no_predictor:
                m["pred_s"][active] += dt / active.sum()
            result = self.plan(task, belief, active)
            status = np.asarray(result.status)
            plan_wall = float(np.max(np.asarray(result.wall_s)[active]))
            m["plan_s"][active] += plan_wall / active.sum()
            m["expansions"][active] += np.asarray(result.expansions)[active]
            m["num_iters"][active] += 1
            found = active & (status == search.FOUND)
            for code, name in ((search.NO_PATH, "no_path"), (search.TIMEOUT, "plan_timeout"),
                               (search.CAPACITY, "plan_timeout")):
                hit = active & (status == code)
                failure[hit] = name
                active &= ~hit
            stats = {"active": n_active, "plan_s": plan_wall,
                     "plan_failed": n_active - int(found.sum())}
            if not found.any():
                _report(progress, it, stats, t_iter)
                continue
            q_path, n_vert = self.paths(task, belief, result)
            it_keys = jax.vmap(jax.random.fold_in, in_axes=(0, None))(keys, it)
            ex = self._execute(q_path, n_vert, task.true_dist, it_keys)
            found_j = jnp.asarray(found)
            m["exec_s"][found] += np.asarray(ex.exec_s)[found]
            m["path_length"][found] += np.asarray(ex.path_length)[found]
            contact = np.asarray(ex.contact) & found
            m["num_contacts"][contact] += 1
            reached = found & np.asarray(ex.reached)
            m["success"][reached] = True
            belief = self._update(belief, ex, result.path, it_keys, found_j & ~jnp.asarray(reached),
                                  jnp.broadcast_to(unknown, (b,) + unknown.shape))
            active &= ~reached
            _report(progress, it, stats, t_iter)
        failure[active] = "max_iters"
        m["failure"] = failure
        m["total_s"] = m["plan_s"] + m["exec_s"] + m["pred_s"]
        return m, belief


def _report(progress, it: int, stats: dict, t_iter: float) -> None:
    if progress is not None:
        progress(it, dict(stats, iter_s=time.perf_counter() - t_iter))


def _z_of_path(path_z, ex):
    """Relative lattice vertex where the robot stands after execution."""
    last = jnp.maximum(ex.n_done, 0)
    return path_z[last]

