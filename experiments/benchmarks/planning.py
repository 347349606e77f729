"""`bench plan` and `bench step`: plan calls and one search step's edge costs, for CHS with
given numbers of hypothesis sets (`hypotheses`: made the way the loop makes them).

    python -m experiments.bench plan  [--scenes 20 --batch 200 --kappas 0,5,15]
    python -m experiments.bench step  [--batch 200 --kappas 0,5,15]   (one step's edge costs)

Each writes results/bench/plan[_step]_<domain>_<device>.json.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax import world
from blindjax.compose import build_loop
from blindjax.loop import Loop, LoopConfig, Task, task_of
from blindjax.planning import chs, costs, search
from blindjax.planning.lattice import action_delta
from blindjax.planning.search import SearchSettings
from blindjax.world import scenes as scene_lib
from experiments.runner.bench_io import timed, write_bench


def hypotheses(grid, robot, task: Task, true_dist, n: int, key,
               slots: int = LoopConfig.n_kappa) -> costs.CostData:
    """CHS data with up to n hypothesis sets per scene, made the way the loop makes them
    (true_dist: (B, X, Y, Z) distance fields of the true occupancy).

    Each contact is the first configuration that touches a true obstacle on a straight joint
    motion from q_start towards a target sampled around the start-goal segment; motions that
    touch known occupancy first are dropped (the planner never enters it). The configurations
    before the contact are known-free: their voxels are subtracted from every set, as the loop
    subtracts every executed sweep. A set is the voxels of the links from the first touching
    one to the end, inside the unknown region. A scene with fewer than n such contacts keeps
    the remaining slots empty (`sets_mean` reports it), as it keeps the `slots` - n slots
    after them (the loop plans with every slot, used or not).
    """
    b = task.q_start.shape[0]
    data = costs.empty_cost_data(grid, max(n, slots), 128, 1)
    data = jax.tree.map(lambda x: jnp.broadcast_to(x, (b,) + x.shape), data)
    data = data.replace(known_dist=task.known_dist)
    if n == 0:
        return data
    margin = world.swept_margin(grid)
    n_try, n_walk = 256, 48
    region = task.unknown
    max_radius = float(np.max(np.asarray(robot.sphere_radius)))
    far = jnp.array([1e3, 1e3, 1e3, 0.0])

    @jax.jit
    def one(d, q_start, q_goal, true_dist, known_dist, k):
        k1, k2 = jax.random.split(k)
        u = jax.random.uniform(k1, (n_try, 1), minval=0.2, maxval=1.0)
        target = (1 - u) * q_start + u * q_goal + 0.15 * jax.random.normal(k2, (n_try, 6))
        s = jnp.linspace(0.0, 1.0, n_walk)[None, :, None]
        walk = q_start + s * (target - q_start)[:, None, :]               # (n_try, T, 6)
        sph = robot_lib.link_spheres(robot, walk)                          # (n_try, T, S, 4)
        hit = world.spheres_hit(grid, true_dist, sph, margin)              # (n_try, T, S)
        col = jnp.any(hit, -1)
        t_col = jnp.argmax(col, axis=-1)                                   # first touching sample
        steps = jnp.arange(n_walk)
        known = jnp.any(world.spheres_hit(grid, known_dist, sph, margin), -1)
        ok = (jnp.any(col, -1) & (t_col > 0)
              & ~jnp.any(known & (steps <= t_col[:, None]), -1))
        order = jnp.argsort(jnp.where(ok, 0, 1))[:n]                        # contacts first
        free = jnp.zeros(grid.shape, bool)
        for slot in range(n):
            i = order[slot]
            before = (steps < t_col[i])[:, None, None] & ok[i]
            swept = jnp.where(before, sph[i], far).reshape(-1, 4)
            free |= world.sphere_voxels(grid, swept, margin, max_radius)
        for slot in range(n):
            i = order[slot]
            at = hit[i, t_col[i]]
            first = jnp.min(jnp.where(at, robot.sphere_link, 99))
            mask = chs.hypothesis_voxels(grid, robot, walk[i, t_col[i]], first, region & ~free)
            d = chs.add_hypothesis(d, slot, mask & ok[i], jax.random.fold_in(k, slot))
        return costs.subtract_free(d, free)

    keys = jax.random.split(key, b)
    out = [one(jax.tree.map(lambda x, i=i: x[i], data), task.q_start[i], task.q_goal[i],
               true_dist[i], task.known_dist[i], keys[i]) for i in range(b)]
    return jax.tree.map(lambda *x: jnp.stack(x), *out)


def make_loop(scenes, robot, config: LoopConfig) -> Loop:
    """The loop of the benchmarks: CHS, the geometric backend and the oracle localizer."""
    return build_loop(scenes.domain, loop=config, robot=robot)


def _status_counts(status) -> dict[str, int]:
    names, counts = np.unique(np.asarray(status), return_counts=True)
    return {search.STATUS_NAMES[int(k)]: int(c) for k, c in zip(names, counts)}


def bench_plan(n_scenes: int, batch: int, kappas: list[int], domain: str = "pipes",
               pop_batch: int = 256, capacity: int = 2 ** 19,
               eps: float = 2.0, single_pop_batch: int | None = None) -> Path:
    """Plan-call timings for CHS with each number of hypothesis sets in `kappas`: n_scenes
    single-scene calls (popping `single_pop_batch` nodes per step, default pop_batch: one scene
    alone needs more nodes per step to fill an accelerator) and one call for `batch` scenes."""
    single_pop_batch = pop_batch if single_pop_batch is None else single_pop_batch
    robot = robot_lib.ur10e()
    sc = scene_lib.sample(domain, jax.random.key(3), max(n_scenes, batch))
    grid = sc.grid
    task, true_dist = task_of(sc), task_of(sc, full_knowledge=True).known_dist
    cfg = LoopConfig(search=SearchSettings(pop_batch=pop_batch, capacity=capacity, eps=eps))
    st = cfg.search
    loop = make_loop(sc, robot, cfg)
    belief = loop.init_belief(task)
    lattice, z_goal = loop.lattices(task, belief)
    results = []
    for n_k in kappas:
        data = hypotheses(grid, robot, task, true_dist, n_k, jax.random.key(n_k))
        sets = np.asarray(jnp.sum(jnp.any(data.kappa_valid, axis=-1), axis=-1))
        data = costs.pack_sets(data.replace(z_offset=belief.z))  # as the loop does
        voxel_slots = data.kappa_idx.shape[-2]

        def run(sl, data=data, compact_to=8, pop=st.pop_batch):
            lat = jax.tree.map(lambda x: x[sl], lattice)
            d = jax.tree.map(lambda x: x[sl], data)
            return loop.search(lat, d, z_goal[sl], pop_batch=pop, compact_to=compact_to)

        single = []
        status = []
        exp = []
        run(slice(0, 1), pop=single_pop_batch)  # compile
        for i in range(n_scenes):
            t = time.perf_counter()
            r = run(slice(i, i + 1), pop=single_pop_batch)
            single.append(time.perf_counter() - t)
            status.append(int(r.status[0]))
            exp.append(int(r.expansions[0]))
        run(slice(0, batch))  # compile the batched shapes
        batched = {}
        for compact_to in (8, 0):  # the last few running scenes continue in a batch of 8, or not
            t = time.perf_counter()
            rb = run(slice(0, batch), compact_to=compact_to)
            t_batch = time.perf_counter() - t
            st = np.asarray(rb.status)
            batched[compact_to] = {
                "batch": batch, "compact_to": compact_to, "plan_batch_s": t_batch,
                "plan_per_scene_ms": 1e3 * t_batch / batch,
                "found_fraction": float(np.mean(st == search.FOUND)),
                "timeout_fraction": float(np.mean(st == search.TIMEOUT)),
                "status_counts": _status_counts(st),
                "expansions_median": float(np.median(np.asarray(rb.expansions)))}
        results.append({
            "n_kappa": n_k, "sets_mean": float(sets[:batch].mean()), "voxel_slots": voxel_slots,
            "batch": 1, "single_pop_batch": single_pop_batch,
            "plan_median_ms": 1e3 * float(np.median(single)),
            "plan_p95_ms": 1e3 * float(np.percentile(single, 95)),
            "found_fraction": float(np.mean(np.array(status) == search.FOUND)),
            "status_counts": _status_counts(status),
            "expansions_median": float(np.median(exp)),
            "batched": batched[8], "batched_no_compaction": batched[0]})
        print(results[-1], flush=True)
        # Written after every kappa, so a run cut short still leaves what it measured.
        path = write_bench(f"plan_{domain}" + ("" if eps == 2.0 else f"_eps{eps:g}"), {
            "domain": domain, "eps": st.eps, "pop_batch": st.pop_batch,
            "capacity": st.capacity, "resolution_rad": loop.resolution.tolist(),
            "timeout_s": st.timeout_s,
            "hypotheses": "up to n_kappa sets from first contacts of straight motions from "
                          "q_start, minus the voxels those motions swept (bench.hypotheses)",
            "note": "time per plan call from q_start with the given CHS hypothesis sets; "
                    "batched = one call for `batch` scenes", "results": results},
            echo=n_k == kappas[-1])
    return path


def bench_step(batch: int, kappas: list[int], domain: str = "pipes", pop_batch: int = 256) -> Path:
    """One search step's edge-cost call, alone: `batch` scenes x pop_batch * 12 edges (a step's
    successors) around the start-goal segments, for CHS with each number of hypothesis sets.
    Shows what the sets add to a step (the CHS count), which bounds the batched plan time."""
    robot = robot_lib.ur10e()
    n_scenes = min(batch, 4)  # the scenes (and their sets) repeat over the batch
    sc = scene_lib.sample(domain, jax.random.key(3), n_scenes)
    task, true_dist = task_of(sc), task_of(sc, full_knowledge=True).known_dist
    loop = make_loop(sc, robot, LoopConfig())
    res, m = np.asarray(loop.resolution), pop_batch * 12
    rng = np.random.default_rng(0)
    s = np.arange(batch) % n_scenes
    q_start, q_goal = np.asarray(task.q_start)[s, None], np.asarray(task.q_goal)[s, None]
    u = rng.uniform(0.0, 1.0, (batch, m, 1))
    q_from = (1 - u) * q_start + u * q_goal + rng.normal(0.0, 0.05, (batch, m, 6))
    action = rng.integers(0, 12, (batch, m))
    step = action_delta(6)[action] * res
    args = (jnp.asarray(q_from, jnp.float32), jnp.asarray(q_from + step, jnp.float32),
            jnp.zeros((batch, m, 6), jnp.int32), jnp.asarray(action, jnp.int32))
    edge_cost = jax.jit(jax.vmap(loop.edge_cost))
    rows = []
    for n_k in kappas:
        data = hypotheses(sc.grid, robot, task, true_dist, n_k, jax.random.key(n_k))
        data = costs.pack_sets(jax.tree.map(lambda x: x[s], data))
        rows.append({"n_kappa": n_k, "voxel_slots": data.kappa_idx.shape[-2],
                     "edge_cost_ms": 1e3 * timed(edge_cost, data, *args)})
    return write_bench(f"plan_step_{domain}", {
        "domain": domain, "batch": batch, "pop_batch": pop_batch, "edges_per_scene": m,
        "note": "one call of the edge cost on a step's successors (no search); the sets are "
                "bench.hypotheses'", "results": rows})


def add_plan_arguments(ap):
    ap.add_argument("--scenes", type=int, default=10, help="single-scene calls")
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--kappas", default="0,5,15")
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--pop-batch", type=int, default=256)
    ap.add_argument("--eps", type=float, default=2.0,
                    help="Weighted A* weight (the planner configs' default is 2)")
    ap.add_argument("--single-pop-batch", type=int, default=None,
                    help="nodes popped per step in the single-scene calls (default: --pop-batch)")
    ap.add_argument("--capacity", type=int, default=2 ** 19,
                    help="node slots per scene (pop_batch * 12 per step, ~1 step per path edge)")


def run_plan(a):
    bench_plan(a.scenes, a.batch, [int(x) for x in a.kappas.split(",")], a.domain, a.pop_batch,
               a.capacity, a.eps, a.single_pop_batch)


def add_step_arguments(ap):
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--kappas", default="0,5,15")
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--pop-batch", type=int, default=256)


def run_step(a):
    bench_step(a.batch, [int(x) for x in a.kappas.split(",")], a.domain, a.pop_batch)
