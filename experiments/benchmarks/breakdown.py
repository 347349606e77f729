"""Where a Table I job's wall time goes, iteration by iteration, and how much of its batch works.

    python -m experiments.bench breakdown [--domain pipes --planner chs --predictor none]
        [--scenes 8] [OVERRIDE ...]
    python -m experiments.bench breakdown --from-trials DIR [DIR ...]

The first form runs one `experiment=table1` batch of --scenes scenes (the deterministic plan
budget; OVERRIDEs are Hydra's, e.g. `loop.max_iters=5`) through the runner's Job, after one
warm-up batch of the same size that compiles everything, and records for every iteration the
lanes that entered it and the wall seconds of its stages: predict, Ŵ's cost levels, the plan,
execution, localization, the belief update, and `host_s`, the iteration's wall time less its
stages. Writes results/bench/breakdown_<device>.json.

The second reads the trials of jobs that ran (e.g. `results/tables/table1_sweep/*`, trials and
config.yaml) and writes results/bench/lane_utilization.json: per job, the lanes active in
each iteration of each batch, and lane_utilization.png, their curves. With --table-wall-s S
(the whole run's wall seconds, measured by whoever ran it; --parallel-jobs N: how many ran side
by side) it also writes results/bench/table1_<device>.json, the record of one Table I run: the
device, the jobs, table_wall_s, lane_utilization and each job's wall time (its compile.json).
With --alone DIR... (some of those jobs run again one at a time on the same machine) the record
also compares them: each one's wall alone and side by side, the trials that differ (any column but
the clock's; there must be none), and the job-by-job estimate (the jobs' count times the mean
wall alone) over table_wall_s. With --provenance instead (a table assembled from jobs run on
several machines or days) it writes results/bench/table1_rows.json alone: each job's device,
jax version, predictor weights (their digest), batch size, lane utilization and its last
process's trials and wall seconds (compile.json; a job resumed across calls records only its
last process), the jobs of each device and the lane utilization of them all.

Both report the figure of merit `lane_utilization`: useful lane-iterations (a lane whose trial
is still running) over all lane-iterations of the lock-step batches (B x the iterations each
batch ran). It depends only on the trials' iteration counts, not on the machine. The first form
also gives `plan_lane_share`, the same inside the plan calls: the lanes' expansions over the
slowest lane's times the lanes that entered (a plan call lasts as long as its slowest lane).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from experiments.runner.bench_io import OUT, device_name, slug, write_bench
from experiments.runner.config import CONFIG_DIR, to_spec
from experiments.runner.job import Job
from experiments.runner.store import META_FILE, differing_trials

STAGES = ("pred_s", "levels_s", "plan_s", "exec_s", "localize_s", "update_s")


def lane_utilization(iterations_per_batch: list[np.ndarray]) -> dict:
    """Useful over all lane-iterations of lock-step batches, from each batch's trials' counts."""
    useful = sum(int(n.sum()) for n in iterations_per_batch)
    total = sum(len(n) * int(n.max(initial=0)) for n in iterations_per_batch)
    return {"useful_lane_iterations": useful, "lane_iterations": total,
            "lane_utilization": round(useful / total, 4) if total else None}


def active_per_iteration(n_iters: np.ndarray) -> list[int]:
    """Lanes still running in iterations 1, 2, ... of one batch."""
    return [int((n_iters >= i).sum()) for i in range(1, int(n_iters.max(initial=0)) + 1)]


def _batch_size(job_dir: Path, n: int) -> int:
    config = job_dir / "config.yaml"
    if not config.exists():
        config = job_dir / ".hydra" / "config.yaml"
    if not config.exists():
        return n  # one batch: what a job without its config most likely ran
    return int(OmegaConf.load(config).get("batch_size") or n)


def _job_key(job_dir: Path) -> str:
    return str(job_dir).rstrip("/")


def from_trials(job_dirs: list[Path]) -> dict:
    jobs, batches_all = {}, []
    for job_dir in job_dirs:
        trials = job_dir / "trials.parquet"
        if not trials.exists():
            raise SystemExit(f"error: {job_dir} holds no trials.parquet")
        rows = sorted(_rows(job_dir), key=lambda r: r["scene_index"])
        n_iters = np.asarray([r["num_iters"] for r in rows], np.int64)
        b = _batch_size(job_dir, len(rows))
        batches = [n_iters[k:k + b] for k in range(0, len(n_iters), b)]
        batches_all += batches
        device = None
        record = job_dir / "compile.json"
        if record.exists():
            device = json.loads(record.read_text()).get("device")
        first = rows[0]
        jobs[_job_key(job_dir)] = {
            "job": f"{first['domain']}/{first['planner']}+{first['predictor']}",
            "device": device, "trials": len(rows), "batch_size": b,
            **lane_utilization(batches),
            "active_per_iteration": [active_per_iteration(n) for n in batches]}
    return {"jobs": jobs, "all_jobs": lane_utilization(batches_all),
            "note": "lane_utilization: useful lane-iterations (trial still running) over all "
                    "lane-iterations of lock-step batches; from the trials' num_iters alone"}


def _walls_and_device(job_dirs: list[Path]) -> tuple[dict[str, float], str]:
    """Each job's wall time and the one device they all ran on (their compile.json)."""
    walls, devices = {}, set()
    for job_dir in job_dirs:
        path = job_dir / "compile.json"
        if not path.exists():
            raise SystemExit(f"error: {job_dir} holds no compile.json (the job's wall time)")
        run = json.loads(path.read_text())
        walls[_job_key(job_dir)] = run["wall_s"]
        devices.add(run.get("device"))
    if len(devices) != 1:
        raise SystemExit(f"error: the jobs ran on different devices: {sorted(map(str, devices))}")
    return walls, devices.pop()


def table_record(record: dict, job_dirs: list[Path], table_wall_s: float,
                 parallel_jobs: int) -> dict:
    """One Table I run: the lane-utilization record with each job's wall time and the run's."""
    walls, device = _walls_and_device(job_dirs)
    jobs = {k: {"job": j["job"], "trials": j["trials"], "batch_size": j["batch_size"],
                "wall_s": walls[k], "lane_utilization": j["lane_utilization"]}
            for k, j in record["jobs"].items()}
    return {"device": device, "jobs": jobs, "n_jobs": len(jobs),
            "parallel_jobs": parallel_jobs, "table_wall_s": table_wall_s,
            "sum_of_job_walls_s": round(sum(walls.values()), 1),
            "lane_utilization": record["all_jobs"]["lane_utilization"],
            "note": "table_wall_s: the whole run, measured by its caller; a job's wall_s is its "
                    "own (jobs side by side overlap); lane_utilization as in lane_utilization.json"}


def provenance_record(record: dict, job_dirs: list[Path]) -> dict:
    """Where each job of an assembled table ran (compile.json), beside its lane utilization."""
    jobs, devices = {}, {}
    for job_dir in job_dirs:
        path = job_dir / "compile.json"
        if not path.exists():
            raise SystemExit(f"error: {job_dir} holds no compile.json (where the job ran)")
        run, j = json.loads(path.read_text()), record["jobs"][_job_key(job_dir)]
        meta = job_dir / META_FILE
        predictor = json.loads(meta.read_text()).get("predictor", {}) if meta.exists() else {}
        jobs[_job_key(job_dir)] = {
            "job": j["job"], "device": run.get("device"), "jax": run.get("jax"),
            "weights_sha256": predictor.get("weights_sha256"),
            "trials": j["trials"], "batch_size": j["batch_size"],
            "lane_utilization": j["lane_utilization"],
            "last_process_trials": run.get("trials_run"), "last_process_wall_s": run.get("wall_s")}
        devices.setdefault(str(run.get("device")), []).append(j["job"])
    return {"devices": devices, "jobs": jobs, "n_jobs": len(jobs),
            "lane_utilization": record["all_jobs"]["lane_utilization"],
            "note": "a table assembled from jobs run apart: no one run's wall time; "
                    "last_process_*: the job's last process (a resumed job ran in several)"}


def _rows(job_dir: Path) -> list[dict]:
    return pq.read_table(job_dir / "trials.parquet").to_pylist()


def alone_record(table: dict, job_dirs: list[Path], alone_dirs: list[Path]) -> dict:
    """Jobs of the run done again one at a time: their walls both ways, the trials that differ,
    and the job-by-job estimate of the whole run (the jobs' count x the mean wall alone)."""
    packed = {table["jobs"][_job_key(d)]["job"]: d for d in job_dirs}
    alone_jobs = from_trials(alone_dirs)["jobs"]
    walls_alone, device = _walls_and_device(alone_dirs)
    if device != table["device"]:
        raise SystemExit(f"error: the jobs alone ran on {device}, the table on {table['device']}")
    both = {}
    for d in alone_dirs:
        job = alone_jobs[_job_key(d)]["job"]
        if job not in packed:
            raise SystemExit(f"error: {d} ran {job}, which the table's jobs do not hold")
        differ = differing_trials(_rows(d), _rows(packed[job]))
        both[job] = {"alone_dir": _job_key(d), "wall_s_alone": walls_alone[_job_key(d)],
                     "wall_s_side_by_side": table["jobs"][_job_key(packed[job])]["wall_s"],
                     "trials": alone_jobs[_job_key(d)]["trials"], "differing_trials": len(differ),
                     "first_differing_scenes": differ[:10]}
    mean_alone = float(np.mean([j["wall_s_alone"] for j in both.values()]))
    estimate = mean_alone * table["n_jobs"]
    return {"alone": both, "alone_mean_wall_s": round(mean_alone, 1),
            "job_by_job_estimate_s": round(estimate, 1),
            "speedup_estimate": round(estimate / table["table_wall_s"], 2),
            "alone_note": f"{len(both)} of the {table['n_jobs']} jobs run again one at a time on "
                          "the same machine (compile.json wall, the process start left out); "
                          "job_by_job_estimate_s: n_jobs x their mean wall; speedup_estimate: "
                          "that over table_wall_s"}


def plot_active_lanes(record: dict, path: Path) -> Path:
    """Lanes working per iteration of each job's first batch, as a share of the batch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for job in record["jobs"].values():
        active = job["active_per_iteration"][0]
        b = len(active) and active[0]
        ax.plot(range(1, len(active) + 1), [a / max(b, 1) for a in active], marker=".",
                label=f"{job['job'].removesuffix('+none')} ({job['lane_utilization']:.2f})")
    ax.set_xlabel("iteration")
    ax.set_ylabel("lanes still working (share of the batch)")
    ax.set_title("Lock-step batches: lanes working per iteration (lane utilization)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def spec_of(args, out_dir: Path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[
            "experiment=table1", f"domain={args.domain}", f"planner={args.planner}",
            f"predictor={args.predictor}", f"n_scenes={2 * args.scenes}",
            f"batch_size={args.scenes}", *args.overrides])
    return to_spec(cfg, output_dir=str(out_dir))


def measure(args) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        job = Job(spec_of(args, Path(tmp)))
        job.run_batch(list(range(args.scenes)))  # compiles every shape (the same batch size)
        per_iter = []

        def record(it, st):
            row = {"iteration": it + 1, "active": st["active"], "ended": st["ended"],
                   "plan_failed": st["plan_failed"], **{k: round(st[k], 4) for k in STAGES},
                   "iter_s": round(st["iter_s"], 4)}
            row["host_s"] = round(st["iter_s"] - sum(st[k] for k in STAGES if k != "levels_s"), 4)
            e = np.asarray(st["expansions"], np.float64)
            row["plan_lane_share"] = round(float(e.sum() / (len(e) * e.max())), 4) if e.max() else None
            per_iter.append(row)

        rows = job.run_batch(list(range(args.scenes, 2 * args.scenes)), progress=record)
    n_iters = np.asarray([r["num_iters"] for r in rows])
    totals = {k: round(sum(r[k] for r in per_iter), 3) for k in (*STAGES, "host_s", "iter_s")}
    shares = {k: round(totals[k] / totals["iter_s"], 4)
              for k in (*STAGES, "host_s") if totals["iter_s"] and k != "levels_s"}
    expansions = [r["plan_lane_share"] for r in per_iter if r["plan_lane_share"] is not None]
    return {"job": f"{args.domain}/{args.planner}+{args.predictor}", "scenes": args.scenes,
            "overrides": args.overrides, "success": float(np.mean([r["success"] for r in rows])),
            **lane_utilization([n_iters]), "iterations": per_iter, "totals_s": totals,
            "share_of_wall": shares,
            "plan_lane_share_mean": round(float(np.mean(expansions)), 4) if expansions else None,
            "note": "stage wall seconds per iteration after a warm-up batch (compiles excluded); "
                    "plan_s includes levels_s; host_s: the iteration's wall time less its stages"}


def add_arguments(ap):
    ap.add_argument("--from-trials", nargs="+", type=Path, metavar="DIR",
                    help="job directories whose trials to read (no run)")
    ap.add_argument("--table-wall-s", type=float, metavar="S",
                    help="with --from-trials: the whole run's wall seconds; also writes "
                         "results/bench/table1_<device>.json")
    ap.add_argument("--parallel-jobs", type=int, default=1, metavar="N",
                    help="with --table-wall-s: jobs that ran side by side")
    ap.add_argument("--alone", nargs="+", type=Path, metavar="DIR",
                    help="with --table-wall-s: some of the jobs run again one at a time on the "
                         "same machine, to compare walls and trials")
    ap.add_argument("--provenance", action="store_true",
                    help="with --from-trials: where each job ran, into "
                         "results/bench/table1_rows.json (a table assembled from several runs)")
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--planner", default="chs")
    ap.add_argument("--predictor", default="none")
    ap.add_argument("--scenes", type=int, default=8, help="scenes of the timed batch")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of the job")


def run(args) -> int:
    if getattr(args, "alone", None) and args.table_wall_s is None:
        raise SystemExit("error: --alone compares with a table run: give --table-wall-s too")
    if args.from_trials:
        record = from_trials(args.from_trials)
        OUT.mkdir(parents=True, exist_ok=True)
        if getattr(args, "provenance", False):
            if args.table_wall_s is not None:
                raise SystemExit("error: --provenance records jobs run apart; "
                                 "--table-wall-s records one run: give one of them")
            rows = provenance_record(record, args.from_trials)
            path = OUT / "table1_rows.json"
            path.write_text(json.dumps(rows, indent=1) + "\n")
            for device, names in rows["devices"].items():
                print(f"{device}: {len(names)} jobs")
            print(f"{rows['n_jobs']} jobs, lane utilization {rows['lane_utilization']} -> {path}")
            return 0
        path = OUT / "lane_utilization.json"
        path.write_text(json.dumps(record, indent=1) + "\n")
        for key, job in record["jobs"].items():
            print(f"{key}: lane utilization {job['lane_utilization']} "
                  f"({job['trials']} trials, batch {job['batch_size']})")
        figure = plot_active_lanes(record, path.with_suffix(".png"))
        print(f"all jobs: {record['all_jobs']['lane_utilization']} -> {path}, {figure}")
        if args.table_wall_s is not None:
            if args.table_wall_s <= 0 or args.parallel_jobs < 1:
                raise SystemExit(f"error: --table-wall-s must be > 0 and --parallel-jobs >= 1, "
                                 f"got {args.table_wall_s} and {args.parallel_jobs}")
            table = table_record(record, args.from_trials, args.table_wall_s, args.parallel_jobs)
            if getattr(args, "alone", None):
                table |= alone_record(table, args.from_trials, args.alone)
                for job, both in table["alone"].items():
                    print(f"{job}: {both['wall_s_alone']} s alone, {both['wall_s_side_by_side']} s "
                          f"side by side, {both['differing_trials']} of {both['trials']} trials differ")
                print(f"job by job (estimate): {table['job_by_job_estimate_s']} s, "
                      f"{table['speedup_estimate']}x the run's {args.table_wall_s} s")
            device = table["device"]
            path = OUT / f"table1_{slug(device)}.json"
            path.write_text(json.dumps(table, indent=1) + "\n")
            print(f"{table['n_jobs']} jobs in {args.table_wall_s} s on {device} -> {path}")
        return 0
    if args.scenes < 1:
        raise SystemExit(f"error: --scenes must be >= 1, got {args.scenes}")
    record = measure(args)
    path = write_bench("breakdown", record, echo=False)
    print(json.dumps({k: record[k] for k in ("job", "lane_utilization", "totals_s",
                                             "share_of_wall", "plan_lane_share_mean")}, indent=1))
    print(f"{device_name()} -> {path}")
    return 0
