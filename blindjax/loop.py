"""The plan–execute loop (the paper's equation 1) over a batch of scenes.

predict → plan → execute → localize → update → ..., until the goal is reached, the iteration
limit passes, or planning fails. The stages come in from outside, each selected by a registry:

    stage     protocol (B scenes leading)                                  package
    plan      LatticePlanner: edge cost, occupancy use, contact folding    blindjax.planning
    execute   Executor(paths, n_vertices, world, keys) -> Execution        blindjax.sim, .hardware
    localize  Localizer(execution, known_free, keys) -> ContactEstimate    blindjax.contact
    predict   Predictor(partial_maps, keys) -> estimates                   blindjax.occupancy

(all registered by name in `blindjax.stages`).

This module composes them and keeps the per-scene bookkeeping; it reads what a robot can
observe (`Execution` without its `truth`) and the contact estimate, never the true world. One
exception, explicit: a predictor that declares `needs_truth` (`predictor=truth`, a bound for
diagnosis, `blindjax.occupancy.truth`) is handed the scenes' truth (`run(..., truth=...)`) and
each execution's true contact point; nothing else reads them.
Finished scenes are masked: they keep their state and stop accruing time.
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
from blindjax.contact import ContactEstimate, Localizer
from blindjax.contracts import Task, task_of
from blindjax.errors import config_error
from blindjax.occupancy import NoPredictor, Predictor, check_prediction, reimpose_known
from blindjax.occupancy.partial_map import (
    CONTACT_MARK,
    CONTACT_MARK_RADIUS_M,
    check_mark,
    partial_map,
    update_map,
)
from blindjax.planning import costs, search
from blindjax.planning.costs import ContactRecord, LatticePlanner
from blindjax.planning.lattice import Lattice
from blindjax.sim import Execution, Executor
from blindjax.world import VoxelGrid, crop, distance_field, lever_arms, paste

FAILURES = ("", "max_iters", "plan_timeout", "plan_capacity", "plan_budget", "no_path", "error")
NO_CLOCK_S = 1e9  # "no wall-clock limit" for search.plan, which needs a finite one
_FAILURE_OF_STATUS = ((search.NO_PATH, "no_path"), (search.TIMEOUT, "plan_timeout"),
                      (search.CAPACITY, "plan_capacity"), (search.BUDGET, "plan_budget"))
FIRST_LINK_SOURCES = ("true", "estimate", "base")


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """Settings of the loop (the `loop:` section of conf/; defaults are the paper's setup where
    it gives one).

    max_iters: a trial fails after this many plan–execute iterations (paper: 20).
    search: the settings of each plan call (`search.SearchSettings`: eps, pop_batch, capacity,
      path_max, the timeout (paper: 5 s) and the deterministic expansion budget, compact_to).
      In conf/ they are `loop.` keys too: `loop.eps`, `loop.plan_timeout_s`,
      `loop.plan_max_expansions`, ... With an expansion budget the wall clock no longer limits
      a plan, so two runs of a job give identical trials on any machine. Every row of a table
      should use the same compact_to.
    n_kappa: CHS hypothesis slots per scene (one per contact); kappa_capacity: voxels per set.
    resolution: (6,) lattice step per joint (rad); None = `default_resolution(robot, grid)`.
    contact_mark, contact_mark_radius_m: how a contact is marked in the partial map, which Ŵ
      and every predictor read (`blindjax.occupancy.partial_map`: `estimate`, the default, the
      voxels q_col newly entered within 3 cm of the estimate; `snapped`; `point`).
    first_link: where CHS takes the first colliding link of a hypothesis set from: `true`
      (the simulation's truth, as the paper's simulation), `estimate` (the link of the contact
      estimate, as on a real arm) or `base` (link 1: the whole arm).
    """

    max_iters: int = 20
    search: search.SearchSettings = search.SearchSettings()
    n_kappa: int = 20
    kappa_capacity: int = 128
    resolution: tuple[float, ...] | None = None
    contact_mark: str = CONTACT_MARK
    contact_mark_radius_m: float = CONTACT_MARK_RADIUS_M
    first_link: str = "true"

    def __post_init__(self):
        if self.max_iters < 1:
            raise config_error("max_iters", self.max_iters, ">= 1")
        for name in ("n_kappa", "kappa_capacity"):
            if getattr(self, name) < 2:
                raise config_error(name, getattr(self, name), ">= 2")
        if self.resolution is not None:
            res = tuple(float(r) for r in self.resolution)
            if len(res) != 6 or not all(r > 0 and np.isfinite(r) for r in res):
                raise config_error("resolution", self.resolution,
                                   "6 positive radians (one per joint) or null (the default)")
            object.__setattr__(self, "resolution", res)
        check_mark(self.contact_mark, self.contact_mark_radius_m)
        if self.first_link not in FIRST_LINK_SOURCES:
            raise config_error("first_link", self.first_link,
                               f"one of {', '.join(FIRST_LINK_SOURCES)}")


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
class Belief:
    """Per-scene belief and bookkeeping (B leading on every array).

    z: (B, 6) int32 current vertex (lattice with vertex 0 at q_goal). free / contact: (B,X,Y,Z)
    known-free voxels and voxels at estimated contacts. data: CostData (B, ...). n_kappa and
    n_invalid: (B,) int32 slots used. n_marked: (B,) int32 contacts whose mark left at least
    one voxel that was unknown and not known free when it was made. estimate: (B, X, Y, Z)
    float32 Ŵ over the grid.
    """

    z: jax.Array
    free: jax.Array
    contact: jax.Array
    data: costs.CostData
    n_kappa: jax.Array
    n_invalid: jax.Array
    n_marked: jax.Array
    estimate: jax.Array


def _z_of(q, q_goal, res):
    return jnp.round((q - q_goal) / res).astype(jnp.int32)


def _action_of(dz):
    """Lattice action of a unit step dz (6,): 2j for +1 on joint j, 2j + 1 for -1."""
    j = jnp.argmax(jnp.abs(dz))
    return (2 * j + (dz[j] < 0)).astype(jnp.int32)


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


def running_lanes(active, multiple: int = 1) -> tuple[np.ndarray, int]:
    """The lanes a `running_only` predictor samples: the running scenes' indices, padded by
    repeating the first to the next power of two (at least `multiple`, at most the batch), so
    that a batch compiles the sampler for a few sizes only; and how many are real."""
    idx = np.flatnonzero(np.asarray(active))
    b, n = len(active), len(idx)
    size = max(int(multiple), 1 << max(n - 1, 0).bit_length())
    size = b if size >= b else -(-size // multiple) * multiple
    return np.concatenate([idx, np.full(size - n, idx[0] if n else 0, idx.dtype)]), n


def _pad_scenes(tree, n: int):
    """Repeat the last scene so that the leading axis has length n."""
    return jax.tree.map(
        lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], n - x.shape[0], axis=0)]), tree)


class Loop:
    """Builds the jitted stages for one grid, robot and configuration, then runs batches.

    planner, executor, localizer, predictor: the stages (`blindjax.stages` builds them by name;
    predictor None = `predictor=none`).
    mesh: split the scenes of each batch across its devices (`scene_mesh()`); batches are
    padded to a multiple of the device count. None = the default device only.
    """

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot, config: LoopConfig,
                 unknown_offset: tuple[int, int, int], unknown_shape: tuple[int, int, int], *,
                 planner: LatticePlanner, executor: Executor, localizer: Localizer,
                 predictor: Predictor | None = None, mesh: Mesh | None = None):
        self.grid, self.robot, self.config = grid, robot, config
        if getattr(localizer, "needs_signals", False) and not executor.records_signals:
            raise ValueError(f"contact={localizer.name} needs a backend that records joint "
                             f"signals (backend=mjx); backend={executor.name} records none")
        predictor = NoPredictor() if predictor is None else predictor
        self.planner, self.executor, self.localizer = planner, executor, localizer
        self.predictor = predictor
        self.needs_truth = bool(getattr(predictor, "needs_truth", False))
        self.mesh = mesh
        self.offset, self.shape = tuple(unknown_offset), tuple(unknown_shape)
        res = config.resolution or default_resolution(robot, grid)
        self.resolution = np.asarray(res, np.float64)
        self.edge_cost = planner.make_edge_cost(predictor.informative, self.resolution)
        self.heuristic = costs.make_heuristic(self.resolution)
        self.uses_estimate = planner.uses_occupancy(predictor.informative)
        self._update = jax.jit(jax.vmap(self._update_one))
        self._partial = jax.jit(jax.vmap(partial_map, in_axes=(0, 0, None)))
        self._reimpose = jax.jit(self._reimpose_crop)
        self._levels = jax.jit(jax.vmap(
            lambda w: costs.level_distance_fields(grid, w, distance_field)))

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
                        n_marked=jnp.zeros((b,), jnp.int32),
                        estimate=jnp.zeros((b,) + self.grid.shape, jnp.float32))
        return shard_scenes(belief, self.mesh)

    def _crop(self, w):
        return crop(w, self.offset, self.shape)

    def _reimpose_crop(self, w, pred, free, contact):
        """Ŵ over the grid: the prediction inside the unknown region, with the known voxels
        restored (free 0, contact 1; `occupancy.reimpose_known`)."""
        return paste(w, reimpose_known(pred, self._crop(free), self._crop(contact)), self.offset)

    def predict(self, belief: Belief, unknown, keys, truth=None, active=None) -> Belief:
        """Ŵ = predictor(partial map) inside the unknown region, known voxels re-imposed.
        truth: the truth a `needs_truth` predictor reads (None for every other).
        active: (B,) bool, the scenes still running; a `running_only` predictor is given those
        only (`running_lanes`) and the others keep their Ŵ (one that reads the truth is given
        every scene). None = every scene.

        Raises ValueError when the predictor returns the wrong shape, NaN or values outside
        [0, 1] (checked on the host: one small reduction per call).
        """
        w = self._partial(belief.free, belief.contact, unknown)
        maps = self._crop(w)
        lanes = None
        if (active is not None and getattr(self.predictor, "running_only", False)
                and not self.needs_truth and not np.all(active)):
            lanes = running_lanes(active, 1 if self.mesh is None else self.mesh.size)
            maps, keys = maps[lanes[0]], keys[lanes[0]]
        pred = self.predictor(maps, keys, truth) if self.needs_truth else self.predictor(maps, keys)
        check_prediction(self.predictor.name, pred, maps.shape)
        if lanes is not None:
            idx, n = lanes
            pred = self._crop(belief.estimate).at[idx[:n]].set(pred[:n])
        return belief.replace(estimate=self._reimpose(w, pred, belief.free, belief.contact))

    def with_levels(self, belief: Belief) -> Belief:
        """The belief with Ŵ's level distance fields for the edge cost (when it reads them)."""
        if not self.uses_estimate:
            return belief
        return belief.replace(data=belief.data.replace(level_dist=self._levels(belief.estimate)))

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

    def search(self, lattice: Lattice, data: costs.CostData, z_goal, *,
               timeout_s: float | None = None, max_steps: int = 1_000_000,
               compact_to: int | None = None, pop_batch: int | None = None) -> search.PlanResult:
        """The one planning entry: Weighted A* with this loop's edge cost, heuristic and
        settings (the loop, the runner's solvability filter and the benchmarks call it).

        data: packed cost data (`costs.pack_sets`). timeout_s: default the loop's
        plan_timeout_s, or no wall-clock limit under plan_max_expansions. max_steps: a
        deterministic budget of search steps per scene. compact_to, pop_batch: default the
        loop's.
        """
        settings = self.config.search
        if timeout_s is None:
            timeout_s = settings.timeout_s if settings.max_expansions is None else NO_CLOCK_S
        overrides = {k: v for k, v in (("compact_to", compact_to), ("pop_batch", pop_batch))
                     if v is not None}
        settings = dataclasses.replace(settings, timeout_s=timeout_s, **overrides)
        return search.plan(lattice, self.edge_cost, data, z_goal, heuristic_fn=self.heuristic,
                           settings=settings, max_steps=max_steps)

    def plan(self, task: Task, belief: Belief, ended=None, **search_kw):
        """Plan from each scene's current vertex with what its belief holds. ended: (B,) bool,
        scenes whose trial is over: their goal becomes their start, so their search ends at
        its first step instead of repeating the plan that failed (a batched plan lasts as long
        as its slowest scene; the others' searches do not depend on it)."""
        lattice, z_goal = self.lattices(task, belief)
        if ended is not None:
            z_goal = np.where(np.asarray(ended)[:, None], 0, z_goal)
        # Every hypothesis slot, used or not: one shape, so one compiled plan per batch size
        # (the edge cost's loops stop at the slots and voxels in use).
        data = costs.pack_sets(belief.data.replace(z_offset=belief.z))
        return self.search(lattice, data, z_goal, **search_kw)

    def paths(self, task: Task, belief: Belief, result: search.PlanResult):
        """Lattice paths -> configurations (B, L, 6) and vertex counts, the goal appended."""
        res = jnp.asarray(self.resolution, jnp.float32)
        q_cur = task.q_goal + belief.z * res
        q = q_cur[:, None, :] + result.path.astype(jnp.float32) * res
        return q, result.path_len

    def _update_one(self, belief_one, ex: Execution, est: ContactEstimate, path_z, key, active,
                    unknown):
        """Fold one execution and its contact estimate into one scene's belief (masked by
        `active`)."""
        b = belief_one
        free, contact, left_mark = update_map(  # the map's rule, shared with the training data
            self.grid, self.robot, self.config.contact_mark, self.config.contact_mark_radius_m,
            b.free, b.contact, ex, est, unknown, active)
        e = jnp.maximum(ex.failed_edge, 0)
        z_from_rel = path_z[e]
        z_abs = z_from_rel + b.z
        action = _action_of(path_z[e + 1] - path_z[e])
        contact_now = ex.contact & active
        first = {"true": est.first_link, "estimate": est.link,
                 "base": jnp.int32(1)}[self.config.first_link]
        record = ContactRecord(
            observed=contact_now, z_abs=z_abs, action=action, q_col=ex.q_col, first_link=first,
            region=unknown & ~free,
            kappa_slot=jnp.minimum(b.n_kappa, b.data.kappa_idx.shape[0] - 1),
            invalid_slot=jnp.minimum(b.n_invalid, b.data.invalid_z.shape[0] - 1), key=key)
        data = costs.subtract_free(self.planner.fold_contact(b.data, record), free)
        z_new = jnp.where(active, _z_of_path(path_z, ex) + b.z, b.z)
        return b.replace(
            z=z_new, free=jnp.where(active, free, b.free), contact=contact, data=data,
            n_kappa=b.n_kappa + (contact_now & self.planner.adds_hypotheses),
            n_invalid=b.n_invalid + contact_now,
            n_marked=b.n_marked + left_mark)

    # -- the loop -------------------------------------------------------------------------
    def run(self, task: Task, world, seeds: np.ndarray,
            progress: Callable[[int, dict], None] | None = None, return_belief: bool = False,
            truth=None):
        """Run the loop on B scenes; returns a dict of per-scene metric arrays (numpy), and the
        final Belief too when return_belief is set.

        world: the executor's view of the same B scenes (`executor.world_of(scenes)`).
        truth: what a predictor that `needs_truth` reads (`predictor.truth_of(scenes)`); it is
        required for such a predictor and refused for any other.
        progress(iteration, stats) is called after every iteration; stats: `active` (scenes
        that entered it), `ended` (scenes whose trial has ended, this iteration's included),
        `plan_failed` (scenes whose search timed out, filled its table or proved no path),
        `expansions` (each entering scene's, in scene order),
        the wall times of the iteration's stages, `pred_s`, `levels_s` (the cost levels of Ŵ),
        `plan_s` (the batched plan, `levels_s` included), `exec_s`, `localize_s`, `update_s`
        (0 where no plan was found), and `iter_s`, the iteration's wall time.
        """
        if self.needs_truth != (truth is not None):
            raise ValueError(
                f"predictor={self.predictor.name} reads the scenes' truth: pass "
                "truth=predictor.truth_of(scenes)" if self.needs_truth else
                f"truth= is only for a predictor that needs it, not {self.predictor.name!r}")
        b_in = task.q_start.shape[0]
        task, world = self.place(task, world)
        b = task.q_start.shape[0]
        if truth is not None and self.mesh is not None:
            truth = shard_scenes(_pad_scenes(truth, b), self.mesh)
        seeds = np.concatenate([seeds, np.repeat(seeds[-1:], b - b_in)])
        m, belief = self._run(task, world, seeds, progress, truth, b_in)
        m = {k: v[:b_in] for k, v in m.items()}
        belief = jax.tree.map(lambda x: x[:b_in], belief)
        return (m, belief) if return_belief else m

    def place(self, task: Task, world=None):
        """The task (and the backend's world) padded to a multiple of the mesh's devices
        (repeating the last scene) and split across them; unchanged without a mesh."""
        if self.mesh is None:
            return task, world
        n_dev = self.mesh.devices.size
        b = task.q_start.shape[0]
        n = -(-b // n_dev) * n_dev
        fields = {k: getattr(task, k) for k in ("known_dist", "q_start", "q_goal")}
        task = task.replace(**shard_scenes(_pad_scenes(fields, n), self.mesh))
        return task, shard_scenes(_pad_scenes(world, n), self.mesh)

    def _localize(self, ex, known_free, keys):
        est = self.localizer(ex, known_free, keys)
        jax.block_until_ready(est.point)
        return est

    def _run(self, task: Task, world, seeds: np.ndarray, progress, truth=None, n_real=None):
        """n_real: the scenes before the mesh's padding (the ended count's)."""
        cfg = self.config
        b = task.q_start.shape[0]
        n_real = b if n_real is None else n_real
        belief = self.init_belief(task)
        unknown = task.unknown
        m = {k: np.zeros(b) for k in ("plan_s", "plan_wall_s", "exec_s", "pred_s",
                                      "contact_s", "path_length")}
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
        pad = jnp.repeat(snap[:, None], cfg.search.path_max - 1, axis=1)
        snap_keys = jax.vmap(lambda k: jax.random.fold_in(k, 10_000))(keys)
        ex = self.executor(jnp.concatenate([path, pad], 1), jnp.full((b,), 2, jnp.int32),
                           world, snap_keys)
        m["exec_s"] += np.asarray(ex.exec_s)
        m["path_length"] += np.asarray(ex.path_length)
        bad_snap = np.asarray(ex.contact)
        failure[bad_snap] = "error"
        active &= ~bad_snap

        # Compile the predict and localize stages outside the clock (as search.plan does for
        # the search): pure calls on the initial belief and the snap execution, results dropped.
        jax.block_until_ready(self.predict(belief, unknown, keys, truth).estimate)
        self._localize(ex, belief.free, snap_keys)
        for it in range(cfg.max_iters):
            if not active.any():
                break
            t = t_iter = time.perf_counter()
            n_active = int(active.sum())
            it_keys = jax.vmap(jax.random.fold_in, in_axes=(0, None))(keys, it)
            pred_keys = jax.vmap(jax.random.fold_in, in_axes=(0, None))(it_keys, 1)
            belief = self.predict(belief, unknown, pred_keys, truth, active)
            jax.block_until_ready(belief.estimate)
            pred_s = time.perf_counter() - t
            m["pred_s"][active] += pred_s / n_active
            t = time.perf_counter()
            belief = self.with_levels(belief)
            jax.block_until_ready(belief.data.level_dist)
            prep = time.perf_counter() - t
            result = self.plan(task, belief, ended=~active)
            status = np.asarray(result.status)
            plan_wall = prep + float(np.max(np.asarray(result.wall_s)[active]))
            m["plan_s"][active] += plan_wall / n_active
            m["plan_wall_s"][active] += plan_wall
            expansions = np.asarray(result.expansions)
            m["expansions"][active] += expansions[active]
            entering = expansions[:n_real][active[:n_real]]
            m["num_iters"][active] += 1
            found = active & (status == search.FOUND)
            for code, name in _FAILURE_OF_STATUS:
                hit = active & (status == code)
                failure[hit] = name
                active &= ~hit
            stats = {"active": n_active, "plan_failed": n_active - int(found.sum()),
                     "expansions": entering,
                     "pred_s": pred_s, "levels_s": prep, "plan_s": plan_wall, "exec_s": 0.0,
                     "localize_s": 0.0, "update_s": 0.0}
            if not found.any():
                _report(progress, it, stats, t_iter, active[:n_real])
                continue
            t = time.perf_counter()
            q_path, n_vert = self.paths(task, belief, result)
            ex = self.executor(q_path, n_vert, world, it_keys)
            m["exec_s"][found] += np.asarray(ex.exec_s)[found] + self.executor.iteration_overhead_s
            stats["exec_s"] = time.perf_counter() - t
            m["path_length"][found] += np.asarray(ex.path_length)[found]
            contact = np.asarray(ex.contact) & found
            m["num_contacts"][contact] += 1
            if truth is not None:  # the bound's own bookkeeping: which objects were touched
                truth = self.predictor.observe(truth, jnp.asarray(contact), ex.truth.contact_point)
            t = time.perf_counter()
            est = self._localize(ex, belief.free, it_keys)
            stats["localize_s"] = time.perf_counter() - t
            if contact.any():  # the paper's Contact Est. (s): the localizer's time per contact
                m["contact_s"][contact] += stats["localize_s"] / int(contact.sum())
            reached = found & np.asarray(ex.reached)
            m["success"][reached] = True
            t = time.perf_counter()
            belief = self._update(belief, ex, est, result.path, it_keys,
                                  jnp.asarray(found & ~reached),
                                  jnp.broadcast_to(unknown, (b,) + unknown.shape))
            jax.block_until_ready(belief.free)
            stats["update_s"] = time.perf_counter() - t
            active &= ~reached
            _report(progress, it, stats, t_iter, active[:n_real])
        failure[active] = "max_iters"
        m["failure"] = failure
        m["num_marked"] = np.asarray(belief.n_marked, np.int32)
        m["total_s"] = m["plan_s"] + m["exec_s"] + m["pred_s"] + m["contact_s"]
        return m, belief


def _report(progress, it: int, stats: dict, t_iter: float, running: np.ndarray) -> None:
    """running: the unpadded scenes still in their trial (the rest have ended)."""
    if progress is not None:
        progress(it, dict(stats, ended=int((~running).sum()),
                          iter_s=time.perf_counter() - t_iter))


def _z_of_path(path_z, ex):
    """Relative lattice vertex where the robot stands after execution."""
    last = jnp.maximum(ex.n_done, 0)
    return path_z[last]


__all__ = ["Belief", "FAILURES", "Loop", "LoopConfig", "Task", "default_resolution", "scene_mesh",
           "shard_scenes", "task_of"]
