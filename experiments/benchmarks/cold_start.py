"""Cold start: seconds from a job's start to its first plan, and what it spent compiling.

    python -m experiments.bench cold-start [--scenes 2] [JOB OVERRIDES ...]
    python -m experiments.bench cold-start --from-job DIR [DIR ...]

The first form runs one `experiment=table1` job (default `domain=pipes planner=chs`, `--scenes`
scenes in one batch) in a fresh process with an empty compilation cache, as a fresh machine
would, and reads the job's own record (`compile.json`, written by `experiments.run`). The second
takes the records of jobs that already ran (the GPU sweep's first job runs on a cold machine with
a fresh cache: it is the measurement). Each record goes into
`results/bench/cold_start_<device>.json` under `DOMAIN/PLANNER+PREDICTOR n=SCENES`:
`first_plan_s` (job start to the first plan's return, scene choice and model loading included),
`compile_s` (XLA compiling, all functions), `search_compile_s` and `search_variants` (the
planner's search loop), the autotune level (`experiments.runner.compiling`) and the job's wall time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from experiments.runner.bench_io import OUT, device_name, slug
from experiments.runner.job import COMPILE_RECORD

SEARCH_FUNCTIONS = ("_run_chunk_split", "init", "result")  # search.plan's jitted pieces


def entry_of(job_dir: Path) -> tuple[str, dict]:
    """(key, bench entry) of a job directory that holds compile.json and trials.parquet."""
    record = json.loads((job_dir / COMPILE_RECORD).read_text())
    rows = pq.read_table(job_dir / "trials.parquet").to_pylist()
    first = rows[0]
    key = f"{first['domain']}/{first['planner']}+{first['predictor']} n={len(rows)}"
    fns = record.get("functions", {})
    search = {f: fns[f] for f in SEARCH_FUNCTIONS if f in fns}
    entry = {k: record.get(k) for k in ("device", "platform", "jax", "xla_gpu_autotune_level",
                                        "first_plan_s", "compile_s", "trace_s", "lower_s",
                                        "n_compiles", "cache_hits", "cache_misses", "wall_s", "trials_run", "batch_size")}
    entry.update(
        search_compile_s=round(sum(v["s"] for v in search.values()), 3),
        search_variants=fns.get("_run_chunk_split", {}).get("n", 0),
        success=sum(r["success"] for r in rows) / len(rows),
        slowest_compiles=dict(list(fns.items())[:8]), job_dir=str(job_dir))
    return key, entry


def run_cold(scenes: int, overrides: list[str]) -> Path:
    """Run one job in a fresh process with an empty compilation cache; its directory."""
    out = Path(tempfile.mkdtemp(prefix="cold_start-"))
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(out / "jax_cache"))
    cmd = [sys.executable, "-m", "experiments.run", "experiment=table1", "hydra.mode=RUN",
           "domain=pipes", "planner=chs", f"n_scenes={scenes}", f"batch_size={scenes}",
           *overrides, f"hydra.run.dir={out / 'job'}", "hydra/job_logging=disabled"]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, env=env, check=True)
    return out / "job"


def write(entries: dict[str, dict]) -> Path:
    path = OUT / f"cold_start_{slug(device_name())}.json"
    record = json.loads(path.read_text()) if path.exists() else {"jobs": {}}
    record["jobs"].update(entries)
    record.update(device=device_name(), date=time.strftime("%Y-%m-%d %H:%M:%S"),
                  note="first_plan_s: job start to the first plan's return; compile_s: XLA "
                       "compile seconds of the whole job (experiments.runner.compiling.CompileLog); "
                       "fresh compilation cache")
    OUT.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def add_arguments(ap):
    ap.add_argument("--scenes", type=int, default=2, help="scenes of the cold job (one batch)")
    ap.add_argument("--from-job", type=Path, nargs="+", default=None,
                    help="job directories that already ran (with compile.json)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of the cold job")


def run(a):
    if a.scenes < 1:
        raise SystemExit(f"error: --scenes must be >= 1, got {a.scenes}")
    dirs = a.from_job or [run_cold(a.scenes, a.overrides)]
    missing = [str(d) for d in dirs if not (d / COMPILE_RECORD).is_file()]
    if missing:
        raise SystemExit(f"error: no {COMPILE_RECORD} in {', '.join(missing)} (a job of "
                         "experiments.run writes it)")
    entries = dict(entry_of(d) for d in dirs)
    path = write(entries)
    for key, e in entries.items():
        print(f"{key}: first plan {e['first_plan_s']} s, compile {e['compile_s']} s "
              f"({e['n_compiles']} compiles; search {e['search_compile_s']} s in "
              f"{e['search_variants']} variant(s)), wall {e['wall_s']} s -> {path}")

