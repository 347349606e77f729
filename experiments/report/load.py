"""The trials of job directories (`load_trials`) and their means per planner, predictor and
domain (`summarize`, `Cell`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from experiments.report.paper import PLAN_NOTES
from experiments.runner.store import PARTS_DIR, TRIALS_FILE, TrialStore

_COLUMN_OF = {"succ": "success", "iters": "num_iters", "plan": "plan_s", "exec": "exec_s",
              "pred": "pred_s", "contact": "contact_s", "total": "total_s"}


def shows_contact(table) -> bool:
    """Whether Contact Est. (s) is shown by default: a backend other than geometric ran."""
    return set(table.column("backend").to_pylist()) != {"geometric"}


@dataclass(frozen=True)
class Cell:
    """Means over the n trials of one (planner, predictor, domain)."""

    n: int
    succ: float
    iters: float
    iters_success: float | None  # mean num_iters of the successful trials; None: none succeeded
    plan: float
    exec: float
    pred: float
    total: float
    contact: float = math.nan  # mean contact_s; NaN for tables written before it existed
    exp_per_plan: float = math.nan  # expansions over plan calls (all trials' sums); NaN: none


def find_job_dirs(paths) -> list[Path]:
    """Job directories under `paths` (each holds trials.parquet and/or the store's parts)."""
    found: set[Path] = set()
    for path in map(Path, paths):
        if not path.is_dir():
            raise FileNotFoundError(f"not a directory: {path}")
        for name in (TRIALS_FILE, PARTS_DIR):  # rglob includes `path` itself
            found.update(p.parent.resolve() for p in path.rglob(name))
    return sorted(found)


def load_trials(paths) -> pa.Table:
    """All trials of the job directories under `paths`, with a `source` column (the job dir).

    Raises ValueError if one scene (same variant, scene_seed and scene_index) is in two job
    directories: pooling them would count it twice.
    """
    tables = []
    for job in find_job_dirs(paths):
        t = TrialStore(job).read()
        if t.num_rows:
            tables.append(t.append_column("source", pa.array([str(job)] * t.num_rows)))
    if not tables:
        raise ValueError(f"no trials found under {', '.join(map(str, paths))}")
    table = pa.concat_tables(tables)
    key = ("domain", "planner", "predictor", "backend", "scene_seed", "scene_index")
    first_source: dict[tuple, str] = {}
    for row in table.select(list(key) + ["source"]).to_pylist():
        k = tuple(row[c] for c in key)
        if k in first_source:
            raise ValueError(f"scene {dict(zip(key, k))} is in both {first_source[k]} and "
                             f"{row['source']}; pass only one of these job directories")
        first_source[k] = row["source"]
    return table


def select_backend(table: pa.Table, backend: str | None = None) -> pa.Table:
    """The trials of `backend`; None: all trials, which must then be of one backend."""
    backends = sorted(set(table.column("backend").to_pylist()))
    if backend is not None:
        if backend not in backends:
            raise ValueError(f"no trials with backend {backend!r} (have {backends})")
        mask = np.array(table.column("backend").to_pylist()) == backend
        return table.filter(pa.array(mask))
    if len(backends) > 1:
        raise ValueError(f"trials of several backends {backends}: choose one with --backend")
    return table


def summarize(table: pa.Table, backend: str | None = None,
              plan_column: str = "plan_s") -> dict[tuple[str, str, str], Cell]:
    """{(planner, predictor, domain): Cell} of means over all trials (failures included), and
    `Cell.iters_success`, the mean num_iters of the successful trials (None if none succeeded).

    `plan_column` (a key of `PLAN_NOTES`) is the column averaged into `Cell.plan`. A cell with
    trials that lack it (tables written before plan_wall_s existed) shows NaN there.
    """
    if plan_column not in PLAN_NOTES:
        raise ValueError(f"plan_column must be one of {tuple(PLAN_NOTES)}, got {plan_column!r}")
    table = select_backend(table, backend)
    if table.num_rows and table.column(plan_column).null_count == table.num_rows:
        raise ValueError(f"no trial has {plan_column} (their tables predate it); "
                         "show plan_s (--plan-column plan_s)")
    column_of = {**_COLUMN_OF, "plan": plan_column}
    keys = {c: np.asarray(table.column(c).to_pylist()) for c in ("planner", "predictor", "domain")}
    values = {m: np.asarray(table.column(c).to_pylist(), dtype=np.float64)  # null -> NaN
              for m, c in column_of.items()}
    expansions = (np.asarray(table.column("expansions").to_pylist(), dtype=np.float64)
                  if "expansions" in table.column_names else np.full(table.num_rows, np.nan))
    cells = {}
    for key in sorted(set(zip(keys["planner"], keys["predictor"], keys["domain"]))):
        sel = ((keys["planner"] == key[0]) & (keys["predictor"] == key[1])
               & (keys["domain"] == key[2]))
        means = {m: float(np.mean(v[sel])) for m, v in values.items()}
        won = sel & (values["succ"] == 1.0)
        iters_success = float(np.mean(values["iters"][won])) if won.any() else None
        plans = float(np.sum(values["iters"][sel]))
        exp_per_plan = float(np.sum(expansions[sel]) / plans) if plans > 0 else math.nan
        cells[tuple(map(str, key))] = Cell(n=int(sel.sum()), iters_success=iters_success,
                                           exp_per_plan=exp_per_plan, **means)
    return cells
