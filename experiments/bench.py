"""Benchmarks (not tests): throughput of the world and planning stages, written as JSON.

    python -m experiments.bench world [--batches 1,1000,100000]
    python -m experiments.bench plan  [--scenes 20 --batch 200 --kappas 0,5,15]

Each writes results/bench/<what>_<device>.json whose keys name metric and unit and which
records the device, the jax version and the settings. Timings exclude compilation (one warm-up
call per shape) and take the median of repeats, synchronising on the outputs.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax import world
from blindjax.loop import Loop, LoopConfig, Task
from blindjax.planning import chs, costs, search
from blindjax.world import scenes as scene_lib
from blindjax.world.scenes import generate

OUT = Path("results/bench")


def device_name() -> str:
    d = jax.devices()[0]
    if d.platform == "cpu":
        return f"cpu: {platform.processor() or platform.machine()} ({jax.device_count()} device)"
    return d.device_kind


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")[:40]


def _timed(fn, *args, repeats=5):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def _write(what: str, record: dict, echo: bool = True) -> Path:
    record = dict(record, device=device_name(), jax=jax.__version__,
                  backend=jax.default_backend(), date=time.strftime("%Y-%m-%d %H:%M:%S"))
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{what}_{_slug(device_name())}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    if echo:
        print(json.dumps(record, indent=2))
    return path


def bench_world(batches: list[int], domain: str = "pipes", max_scenes: int = 4096,
                scene_calls: list[int] | None = None) -> Path:
    """Edge tests and scene generation per second; scene_calls: scenes per jitted generator
    call to compare (default: `generate.default_batch_size()`)."""
    robot = robot_lib.ur10e()
    sc = scene_lib.sample(domain, jax.random.key(0), 4)
    grid = sc.grid
    dist = world.distance_field(grid, jnp.asarray(sc.occupancy[0]))
    n = 4  # samples per lattice edge, as the planner uses them
    rows, scene_rows = [], []
    record = {"edge_samples": n, "spheres": int(robot.num_spheres),
              "grid_shape": list(grid.shape), "edge_tests": rows,
              "scene_generation": scene_rows, "domain": domain}
    for b in batches:
        rng = np.random.default_rng(b)
        q0 = np.asarray(sc.q_goal[0]) + rng.normal(0, 0.3, (b, 6))
        q1 = q0 + rng.normal(0, 0.02, (b, 6))
        fn = jax.jit(lambda a, c: world.edge_collision(grid, dist, robot, a, c, n_samples=n))
        t = _timed(fn, jnp.asarray(q0, jnp.float32), jnp.asarray(q1, jnp.float32))
        rows.append({"batch": b, "edge_tests_per_s": b / t, "edge_test_batch_ms": 1e3 * t})
        print(rows[-1], flush=True)
        _write("world", record, echo=False)
    calls = scene_calls or [generate.default_batch_size()]
    for b in batches:
        b_eff = min(b, max_scenes)
        for per_call in sorted({generate.call_size(b_eff, c) for c in calls}):
            t0 = time.perf_counter()
            generate.sample_seeds(domain, np.arange(b_eff), batch_size=per_call)  # compiles
            t_first = time.perf_counter() - t0
            stats: dict = {}
            t0 = time.perf_counter()
            out = generate.sample_seeds(domain, np.arange(b_eff, 2 * b_eff), batch_size=per_call,
                                        stats=stats)
            jax.block_until_ready(out.occupancy)
            t = time.perf_counter() - t0
            scene_rows.append({"batch": b_eff, "scenes_per_call": per_call,
                               "scenes_per_s": b_eff / t,
                               "attempts": stats["attempts"], "first_call_s": t_first})
            print(scene_rows[-1], flush=True)
            _write("world", record, echo=False)  # partial results survive a deadline
    # Where a call's time goes: geometry (layout, IK, placement, rasterization) vs the whole
    # attempt (plus distance field and collision checks), at the largest call size.
    per_call = max(generate.call_size(min(max(batches), max_scenes), c) for c in calls)
    record["scene_breakdown"] = dict(scenes_per_call=per_call, **generate.benchmark(
        domain, per_call, batch_size=per_call))
    return _write("world", record)


def _hypotheses(grid, robot, task: Task, unknown, n: int, key,
                colliding_only: bool = False) -> costs.CostData:
    """CHS data with n hypothesis sets per scene, from colliding configurations sampled around
    each scene's straight start-goal segment (as contacts would produce them). With fewer than
    n colliding samples the rest come from free ones, unless colliding_only (slots stay empty,
    as no contact could have made them)."""
    b = task.q_start.shape[0]
    data = costs.empty_cost_data(grid, max(n, 1), 128, 1)
    data = jax.tree.map(lambda x: jnp.broadcast_to(x, (b,) + x.shape), data)
    data = data.replace(known_dist=task.known_dist)
    if n == 0:
        return data.replace(kappa_idx=data.kappa_idx[:, :0], kappa_valid=data.kappa_valid[:, :0],
                            kappa_exact=data.kappa_exact[:, :0])
    margin = world.swept_margin(grid)
    n_try = 512

    @jax.jit
    def one(d, q_start, q_goal, dist, k):
        k1, k2 = jax.random.split(k)
        u = jax.random.uniform(k1, (n_try, 1), minval=0.2, maxval=1.0)
        q = (1 - u) * q_start + u * q_goal + 0.15 * jax.random.normal(k2, (n_try, 6))
        sph = robot_lib.link_spheres(robot, q)
        hit = jax.vmap(lambda s: world.spheres_hit(grid, dist, s, margin))(sph)  # (n_try, S)
        first = jnp.min(jnp.where(hit, robot.sphere_link, 99), axis=-1)
        colliding = jnp.any(hit, -1)
        order = jnp.argsort(jnp.where(colliding, 0, 1))  # colliding ones first
        for slot in range(n):
            i = order[slot]
            mask = chs.hypothesis_voxels(grid, robot, q[i], first[i], jnp.asarray(unknown))
            if colliding_only:
                mask &= colliding[i]
            d = chs.add_hypothesis(d, slot, mask, jax.random.fold_in(k, slot))
        return d

    keys = jax.random.split(key, b)
    out = [one(jax.tree.map(lambda x, i=i: x[i], data), task.q_start[i], task.q_goal[i],
               task.true_dist[i], keys[i]) for i in range(b)]
    return jax.tree.map(lambda *x: jnp.stack(x), *out)


def bench_plan(n_scenes: int, batch: int, kappas: list[int], domain: str = "pipes",
               pop_batch: int = 256, capacity: int = 2 ** 19,
               colliding_only: bool = False, eps: float = 2.0) -> Path:
    robot = robot_lib.ur10e()
    sc = scene_lib.sample(domain, jax.random.key(3), max(n_scenes, batch))
    grid = sc.grid
    unknown = np.zeros(grid.shape, bool)
    (x, y, z), (nx, ny, nz) = sc.unknown_offset, sc.unknown_shape
    unknown[x:x + nx, y:y + ny, z:z + nz] = True
    edt = jax.jit(jax.vmap(lambda o: world.distance_field(grid, o)))
    task = Task(true_dist=edt(jnp.asarray(sc.occupancy)), known_dist=edt(jnp.asarray(sc.known_occupancy)),
                unknown=jnp.asarray(unknown), q_start=jnp.asarray(sc.q_start, jnp.float32),
                q_goal=jnp.asarray(sc.q_goal, jnp.float32))
    cfg = LoopConfig(pop_batch=pop_batch, capacity=capacity, eps=eps)
    loop = Loop(grid, robot, cfg, sc.unknown_offset, sc.unknown_shape)
    belief = loop.init_belief(task)
    lattice, z_goal = loop.lattices(task, belief)
    results = []
    for n_k in kappas:
        data = _hypotheses(grid, robot, task, unknown, n_k, jax.random.key(n_k), colliding_only)
        sets = np.asarray(jnp.sum(jnp.any(data.kappa_valid, axis=-1), axis=-1))
        data = data.replace(z_offset=belief.z)

        def run(sl, data=data, compact_to=8):
            lat = jax.tree.map(lambda x: x[sl], lattice)
            d = jax.tree.map(lambda x: x[sl], data)
            return search.plan(lat, loop.edge_cost, d, z_goal[sl], eps=cfg.eps,
                               heuristic_fn=loop.heuristic, pop_batch=cfg.pop_batch, capacity=cfg.capacity,
                               timeout_s=cfg.plan_timeout_s, path_max=cfg.path_max,
                               compact_to=compact_to)

        single = []
        status = []
        exp = []
        run(slice(0, 1))  # compile
        for i in range(n_scenes):
            t = time.perf_counter()
            r = run(slice(i, i + 1))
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
                "expansions_median": float(np.median(np.asarray(rb.expansions)))}
        results.append({
            "n_kappa": n_k, "sets_mean": float(sets[:batch].mean()),
            "batch": 1, "plan_median_ms": 1e3 * float(np.median(single)),
            "plan_p95_ms": 1e3 * float(np.percentile(single, 95)),
            "found_fraction": float(np.mean(np.array(status) == search.FOUND)),
            "expansions_median": float(np.median(exp)),
            "batched": batched[8], "batched_no_compaction": batched[0]})
        print(results[-1], flush=True)
        # Written after every kappa, so a run cut short still leaves what it measured.
        path = _write(f"plan_{domain}" + ("_colliding" if colliding_only else "")
                  + ("" if eps == 2.0 else f"_eps{eps:g}"), {
            "domain": domain, "eps": cfg.eps, "pop_batch": cfg.pop_batch,
            "capacity": cfg.capacity, "resolution_rad": loop.resolution.tolist(),
            "timeout_s": cfg.plan_timeout_s, "colliding_only": colliding_only,
            "note": "time per plan call from q_start with the given CHS hypothesis sets; "
                    "batched = one call for `batch` scenes", "results": results},
            echo=n_k == kappas[-1])
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("what", choices=["world", "plan"])
    ap.add_argument("--batches", default="1,1000,100000")
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--kappas", default="0,5,15")
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--pop-batch", type=int, default=256)
    ap.add_argument("--colliding-only", action="store_true",
                    help="hypothesis sets only from colliding samples (as real contacts)")
    ap.add_argument("--eps", type=float, default=2.0,
                    help="Weighted A* weight (the planner configs' default is 2)")
    ap.add_argument("--capacity", type=int, default=2 ** 19,
                    help="node slots per scene (pop_batch * 12 per step, ~1 step per path edge)")
    ap.add_argument("--scene-calls", default="",
                    help="scenes per generator call to compare, e.g. 1024,4096 (default: the "
                         "generator's default for this device)")
    ap.add_argument("--max-scenes", type=int, default=4096,
                    help="cap on the scene-generation batch (generation is ~1 scene/s on a CPU)")
    a = ap.parse_args(argv)
    if a.what == "world":
        calls = [int(x) for x in a.scene_calls.split(",")] if a.scene_calls else None
        bench_world([int(x) for x in a.batches.split(",")], a.domain, a.max_scenes, calls)
    else:
        bench_plan(a.scenes, a.batch, [int(x) for x in a.kappas.split(",")], a.domain, a.pop_batch,
                   a.capacity, a.colliding_only, a.eps)


if __name__ == "__main__":
    main()
