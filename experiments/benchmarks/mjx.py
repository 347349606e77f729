"""Benchmarks of the MJX backend (not tests), written as JSON under results/bench/.

    python -m experiments.bench mjx step  [--domain pipes --batches 1,64,200,1024]
    python -m experiments.bench mjx loop  [--domain pipes --batch 200 --iters 3]

step: raw `mjx.step` of the scene model (jit of vmap over scenes; steps/s = B · steps / s),
  and the backend's whole control step (controller, MJX step, observer, bookkeeping) measured
  on the scenes' witness paths (lane-steps/s; each lane runs until its path ends).
loop: the plan–execute loop with backend=mjx and contact=oracle on B scenes: wall time per
  iteration (plan + execute + update), the execution stage's share, and the simulated
  execution time per iteration. Compilation is excluded (one warm-up call per shape).
Files: results/bench/mjx_<what>_<device>.json, naming the device (`experiments.bench`).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax.compose import build_loop
from blindjax.loop import LoopConfig, task_of
from blindjax.sim import MjxBackend
from blindjax.sim.mjx_import import mjx
from blindjax.sim.mjx_scene import with_scene
from blindjax.world import scenes as scene_lib
from experiments.runner.bench_io import write_bench


def _tile(tree, b: int):
    return jax.tree.map(lambda x: jnp.asarray(np.resize(np.asarray(x), (b,) + x.shape[1:])),
                        tree)


def witness_paths(scenes, b: int, n_vertices: int = 64):
    """(b, n_vertices, 6) witness paths resampled to n_vertices, tiled to b scenes."""
    w = np.asarray(scenes.witness, np.float64)
    idx = np.linspace(0, w.shape[1] - 1, n_vertices)
    paths = np.stack([np.stack([np.interp(idx, np.arange(w.shape[1]), p[:, j])
                                for j in range(6)], -1) for p in w])
    return np.resize(paths, (b, n_vertices, 6)).astype(np.float32)


def bench_step(domain: str, batches: list[int], repeats: int = 3):
    robot = robot_lib.ur10e()
    sc = scene_lib.sample(domain, jax.random.key(0), min(8, max(batches)))
    backend = MjxBackend(sc.grid, robot)
    world = backend.world_of(sc)
    model = mjx.put_model(backend.scene_model)
    rows = []
    record = {"domain": domain, "config": repr(backend.config), "raw_step": rows,
              "rollout": [], "dt_s": backend.config.observer.dt}
    for b in batches:
        geoms = _tile(world.geoms, b)
        q = jnp.asarray(np.resize(np.asarray(sc.q_start), (b, 6)), jnp.float32)

        @jax.jit
        def steps(geoms, q, n=50):
            def one(g, q0):
                m = with_scene(model, backend.layout, g)
                d = mjx.make_data(m).replace(qpos=q0)
                return jax.lax.fori_loop(0, n, lambda _, d: mjx.step(m, d), d).qpos
            return jax.vmap(one)(geoms, q)

        jax.block_until_ready(steps(geoms, q))
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            jax.block_until_ready(steps(geoms, q))
            ts.append(time.perf_counter() - t)
        t = float(np.median(ts))
        rows.append({"batch": b, "mjx_steps_per_s": b * 50 / t, "step_batch_ms": 1e3 * t / 50})
        print(rows[-1], flush=True)
        write_bench(f"mjx_step_{domain}", record, echo=False)
        paths = witness_paths(sc, b)
        nv = np.full((b,), paths.shape[1], np.int32)
        keys = jax.random.split(jax.random.key(1), b)
        geoms_world = world.replace(geoms=geoms)
        ex = backend(paths, nv, geoms_world, keys)  # compiles
        t = time.perf_counter()
        ex = backend(paths, nv, geoms_world, keys)
        jax.block_until_ready(ex.q_end)
        t = time.perf_counter() - t
        lane_steps = float(np.sum(np.asarray(ex.exec_s))) / backend.config.observer.dt
        loop_steps = backend.max_steps(paths, nv)
        record["rollout"].append({
            "batch": b, "call_s": t, "lane_steps_per_s": lane_steps / t,
            "while_loop_steps_bound": loop_steps,
            "simulated_s_mean": float(np.mean(np.asarray(ex.exec_s))),
            "false_detections": int(np.sum(np.asarray(ex.contact)))})
        print(record["rollout"][-1], flush=True)
        write_bench(f"mjx_step_{domain}", record, echo=False)
    return write_bench(f"mjx_step_{domain}", record)


def bench_loop(domain: str, batch: int, iters: int):
    robot = robot_lib.ur10e()
    sc = scene_lib.sample(domain, jax.random.key(2), batch)
    cfg = LoopConfig(max_iters=iters)
    loop = build_loop(domain, backend="mjx", loop=cfg, robot=robot)
    task, world = task_of(sc), loop.executor.world_of(sc)
    seeds = np.arange(batch)
    loop.run(task, world, seeds)  # compiles every stage
    per_iter = []
    t0 = time.perf_counter()
    m = loop.run(task, world, seeds, progress=lambda it, st: per_iter.append(dict(st, iteration=it)))
    wall = time.perf_counter() - t0
    record = {"domain": domain, "batch": batch, "max_iters": iters, "wall_s": wall,
              "iterations": per_iter,
              "iteration_wall_s_mean": float(np.mean([r["iter_s"] for r in per_iter])),
              "plan_s_mean": float(np.mean([r["plan_s"] for r in per_iter])),
              "simulated_exec_s_per_scene_iteration": float(
                  np.sum(m["exec_s"]) / max(1, np.sum(m["num_iters"]))),
              "success_fraction": float(np.mean(m["success"])),
              "contacts_mean": float(np.mean(m["num_contacts"]))}
    return write_bench(f"mjx_loop_{domain}", record)


def add_arguments(ap):
    ap.add_argument("what", choices=("step", "loop"))
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--batches", default="1,64,200,1024")
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--iters", type=int, default=3)


def run(args):
    if args.what == "step":
        bench_step(args.domain, [int(b) for b in args.batches.split(",")])
    else:
        bench_loop(args.domain, args.batch, args.iters)

