"""Do scenes split across a device mesh give the trials of an unsharded run? (GPU check.)

    python -m experiments.bench shard [--scenes 8] [--domain pipes]

Runs the same scenes twice, on the default device alone and split across a mesh of every local
device (a 1-device mesh on a 1-GPU machine still goes through the sharded code path), and
compares every trial column but the timing ones. Writes results/bench/shard_check_<device>.json.
"""

from __future__ import annotations

import jax
from hydra import compose, initialize_config_dir

from blindjax.loop import scene_mesh
from experiments.runner.bench_io import write_bench
from experiments.runner.config import CONFIG_DIR, to_spec
from experiments.runner.job import Job

TIMING = ("plan_s", "plan_wall_s", "exec_s", "pred_s", "total_s", "batch_wall_s", "n_devices")


def add_arguments(ap):
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--domain", default="pipes")


def run(a):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["~experiment", f"domain={a.domain}",
                                           f"n_scenes={a.scenes}", f"batch_size={a.scenes}"])
    spec = to_spec(cfg, output_dir="/tmp/shard_check")
    indices = list(range(a.scenes))
    plain = Job(spec, mesh=None).run_batch(indices)
    sharded = Job(spec, mesh=scene_mesh()).run_batch(indices)
    diff = [(i, k, p[k], s[k]) for i, (p, s) in enumerate(zip(plain, sharded))
            for k in p if k not in TIMING and p[k] != s[k]]
    write_bench("shard_check", {"scenes": a.scenes, "domain": a.domain,
                           "mesh_devices": len(jax.local_devices()),
                           "identical_rows": not diff, "differences": diff[:20],
                           "success": [r["success"] for r in plain]})
    if diff:
        raise SystemExit(f"{len(diff)} trial values differ between sharded and unsharded runs")

