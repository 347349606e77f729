"""`bench world`: edge tests per second and scene generation per second (and where a scene
generator call's time goes), written to results/bench/world_<device>.json.

    python -m experiments.bench world [--batches 1,1000,100000 --domain pipes --max-scenes 4096
        --scene-calls 1024,4096]
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax import world
from blindjax.world import scenes as scene_lib
from blindjax.world.scenes import generate
from experiments.runner.bench_io import timed, write_bench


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
        t = timed(fn, jnp.asarray(q0, jnp.float32), jnp.asarray(q1, jnp.float32))
        rows.append({"batch": b, "edge_tests_per_s": b / t, "edge_test_batch_ms": 1e3 * t})
        print(rows[-1], flush=True)
        write_bench("world", record, echo=False)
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
            write_bench("world", record, echo=False)  # partial results survive a deadline
    # Where a call's time goes: geometry (layout, IK, placement, rasterization) vs the whole
    # attempt (plus distance field and collision checks), at the largest call size.
    per_call = max(generate.call_size(min(max(batches), max_scenes), c) for c in calls)
    record["scene_breakdown"] = dict(scenes_per_call=per_call, **generate.benchmark(
        domain, per_call, batch_size=per_call))
    return write_bench("world", record)


def add_arguments(ap):
    ap.add_argument("--batches", default="1,1000,100000")
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--scene-calls", default="",
                    help="scenes per generator call to compare, e.g. 1024,4096 (default: the "
                         "generator's default for this device)")
    ap.add_argument("--max-scenes", type=int, default=4096,
                    help="cap on the scene-generation batch (generation is ~1 scene/s on a CPU)")


def run(a):
    calls = [int(x) for x in a.scene_calls.split(",")] if a.scene_calls else None
    bench_world([int(x) for x in a.batches.split(",")], a.domain, a.max_scenes, calls)
