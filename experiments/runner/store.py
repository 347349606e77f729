"""The trial table: one row per (job, scene), stored so that a killed job resumes exactly.

Layout of a store directory (normally a Hydra job's output directory)::

    trials.parquet                  consolidated table, rewritten after every batch
    trials_parts/part-<first>-<last>-<hash>.parquet
                                    one file per appended batch; the source of truth

Every file is written to a temporary name in the same directory and moved into place with
`os.replace`, so a reader sees either the old file or the complete new one, never a torn file.
A part's name is a function of the set of scene indices it holds, so writing the same batch
twice replaces the earlier file instead of adding a second one; reading also drops repeated
scene indices (keeping the first part in name order). If a job dies after writing a part but
before rewriting `trials.parquet`, the part still counts (`read` and `done_indices` use the
parts), and the next `append` or `consolidate` brings `trials.parquet` up to date.

One store holds one variant (domain, planner, predictor, backend) and has one writer. Pass
`meta` (the job's settings, e.g. `experiments.runner.config.resume_key(spec)`) to have the store record
it in `store_meta.json` and refuse to resume a job whose settings changed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

SCHEMA = pa.schema([
    ("success", pa.bool_()),
    ("num_iters", pa.int32()),
    ("plan_s", pa.float64()),
    ("plan_wall_s", pa.float64()),
    ("exec_s", pa.float64()),
    ("pred_s", pa.float64()),
    ("contact_s", pa.float64()),
    ("total_s", pa.float64()),
    ("num_contacts", pa.int32()),
    ("num_marked", pa.int32()),
    ("path_length", pa.float64()),
    ("expansions", pa.int64()),
    ("failure", pa.string()),
    ("scene_seed", pa.int64()),
    ("scene_index", pa.int64()),
    ("domain", pa.string()),
    ("planner", pa.string()),
    ("predictor", pa.string()),
    ("backend", pa.string()),
    ("batch_wall_s", pa.float64()),
    ("n_devices", pa.int32()),
])
"""Columns of the trial table. Times are seconds, cumulative over the trial's iterations.

`plan_s` is each batched plan call's wall time divided among the scenes active in it;
`plan_wall_s` is the summed wall time of the plan calls the trial took part in (its latency).
`contact_s` is the contact localizer's time (the paper's Contact Est.): each localize call's wall
time divided among the scenes that had a contact in it. `num_marked` counts the contacts whose
mark in the partial map survived when it was made (`blindjax.loop.contact_marks`).
"""

ADDED_COLUMNS = ("plan_wall_s", "contact_s", "num_marked")
"""Columns added after trial tables were first written: a file without them reads as null."""

LOOP_FAILURES = ("max_iters", "plan_timeout", "plan_capacity", "plan_budget", "no_path", "error")
# blindjax.hardware.faults.HARDWARE_FAILURES, spelt out (a test holds them equal): importing
# blindjax.hardware here would pull JAX and MuJoCo into every reader of a trial table
HARDWARE_FAILURES = tuple(f"hardware_{reason}" for reason in (
    "protective_stop", "emergency_stop", "connection_lost", "watchdog", "program_stopped", "nan",
    "timeout", "retract_contact", "path_refused", "interrupted", "terminated", "error"))
FAILURES = LOOP_FAILURES + HARDWARE_FAILURES
"""Values of `failure` for a failed trial ('' for a success): `plan_timeout` is the planner's
wall-clock limit, `plan_capacity` its node table filling up, `plan_budget` its deterministic
expansion budget (`loop.plan_max_expansions`) spent; `hardware_<reason>` a real arm's trial
that ended on a fault, SIGINT or SIGTERM (`blindjax.hardware.faults.FAULT_REASONS`)."""

CLOCK_COLUMNS = ("plan_s", "plan_wall_s", "pred_s", "contact_s", "total_s", "batch_wall_s",
                 "n_devices")
"""Columns a clock or the placement measured: the only ones that may differ between two runs of
the same trial under the deterministic plan budget (side by side or alone, any batch size)."""


def differing_trials(rows_a: list[dict], rows_b: list[dict]) -> list[int]:
    """Scene indices whose trials differ in any column but CLOCK_COLUMNS, or that only one of
    the two tables holds."""
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_COLUMNS}  # noqa: E731
    a = {r["scene_index"]: strip(r) for r in rows_a}
    b = {r["scene_index"]: strip(r) for r in rows_b}
    return sorted(i for i in a.keys() | b.keys() if a.get(i) != b.get(i))


VARIANT_COLUMNS = ("domain", "planner", "predictor", "backend")
TRIALS_FILE = "trials.parquet"
PARTS_DIR = "trials_parts"
META_FILE = "store_meta.json"
_TMP_MARK = ".tmp-"

_INT_RANGE = {pa.int32(): (-(2**31), 2**31 - 1), pa.int64(): (-(2**63), 2**63 - 1)}
_NONNEGATIVE = {"num_iters", "num_contacts", "num_marked", "expansions", "scene_index", "plan_s",
                "plan_wall_s", "exec_s", "pred_s", "contact_s", "total_s", "path_length",
                "batch_wall_s", "n_devices"}


def _check_value(row: int, name: str, typ: pa.DataType, value: Any) -> Any:
    """Return `value` as a plain Python value of column `name`, or raise ValueError."""
    def bad(need: str):
        return ValueError(f"trial row {row}: column {name!r} must be {need}, "
                          f"got {value!r} ({type(value).__name__})")

    if typ == pa.bool_():
        if not isinstance(value, (bool, np.bool_)):
            raise bad("a bool")
        return bool(value)
    if pa.types.is_integer(typ):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise bad("an integer")
        lo, hi = _INT_RANGE[typ]
        if not lo <= int(value) <= hi:
            raise bad(f"an integer that fits {typ}")
        out = int(value)
    elif pa.types.is_floating(typ):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                           np.floating)):
            raise bad("a number")
        out = float(value)
        if not math.isfinite(out):
            raise bad("finite")
    else:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if name in _NONNEGATIVE and out < 0:
        raise bad(">= 0")
    return out


def validate_rows(rows: Iterable[Mapping[str, Any]] | pa.Table) -> pa.Table:
    """Rows (mappings, or a pyarrow Table) -> a Table with exactly `SCHEMA`.

    Raises ValueError naming the column (and row) for a missing or unknown column, a value of
    the wrong type or out of range, an inconsistent success/failure pair, or a scene index that
    appears twice.
    """
    if isinstance(rows, pa.Table):
        rows = rows.to_pylist()
    names = SCHEMA.names
    columns: dict[str, list] = {n: [] for n in names}
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise TypeError(f"trial row {i} must be a mapping of column -> value, "
                             f"got {type(row).__name__}")
        missing = [n for n in names if n not in row]
        if missing:
            raise ValueError(f"trial row {i}: missing column {missing[0]!r}")
        unknown = sorted(set(row) - set(names))
        if unknown:
            raise ValueError(f"trial row {i}: unknown column {unknown[0]!r}")
        for f in SCHEMA:
            columns[f.name].append(_check_value(i, f.name, f.type, row[f.name]))
        success, failure = columns["success"][-1], columns["failure"][-1]
        if success and failure != "":
            raise ValueError(f"trial row {i}: column 'failure' must be '' for a success, "
                             f"got {failure!r}")
        if not success and failure not in FAILURES:
            raise ValueError(f"trial row {i}: column 'failure' must be one of {FAILURES} "
                             f"for a failed trial, got {failure!r}")
    seen: set[int] = set()
    for idx in columns["scene_index"]:
        if idx in seen:
            raise ValueError(f"column 'scene_index' repeats {idx} within one batch")
        seen.add(idx)
    return pa.table(columns, schema=SCHEMA)


def read_file(path: str | os.PathLike) -> pa.Table:
    """One trial parquet file as a Table with exactly `SCHEMA`.

    A column of `ADDED_COLUMNS` that the (older) file lacks comes back all null (NaN in numpy
    or pandas); a file lacking any other column raises ValueError naming the file and column.
    """
    present = set(pq.read_schema(path).names)
    missing = [n for n in SCHEMA.names if n not in present and n not in ADDED_COLUMNS]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    return pq.read_table(path, schema=SCHEMA)  # reads absent columns as null


def _write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(f"{path.name}{_TMP_MARK}{os.getpid()}")
    try:
        pq.write_table(table, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _part_name(indices: list[int]) -> str:
    digest = hashlib.sha1(",".join(map(str, sorted(indices))).encode()).hexdigest()[:8]
    return f"part-{min(indices):06d}-{max(indices):06d}-{digest}.parquet"


def _dedupe(table: pa.Table) -> pa.Table:
    """Keep the first row of each scene_index, then sort by scene_index."""
    idx = table.column("scene_index").to_numpy()
    _, first = np.unique(idx, return_index=True)  # unique values come back sorted
    return table.take(pa.array(first))


def _without(tree: dict, paths: tuple[str, ...]) -> dict:
    """A copy of the JSON tree without the leaves at the dotted `paths` (where it has them)."""
    tree = json.loads(json.dumps(tree))
    for path in paths:
        *parents, leaf = path.split(".")
        node = tree
        for key in parents:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(leaf, None)
    return tree


def setting_changes(before: Any, after: Any, unused: Iterable[str] = (),
                    prefix: str = "") -> list[str]:
    """Every leaf path where two JSON trees of settings differ, as 'path: before -> after'
    ('<absent>' where one lacks it), leaving out the dotted paths `unused`."""
    if not prefix and unused:
        before, after = _without(before, tuple(unused)), _without(after, tuple(unused))
    if isinstance(before, dict) and isinstance(after, dict):
        out = []
        for key in sorted(set(before) | set(after), key=str):
            path = f"{prefix}.{key}" if prefix else str(key)
            out += setting_changes(before.get(key, "<absent>"), after.get(key, "<absent>"),
                                   prefix=path)
        return out
    return [] if before == after else [f"{prefix}: {before!r} -> {after!r}"]


class TrialStore:
    """Append-only, resumable trial table of one job in directory `root`."""

    def __init__(self, root: str | os.PathLike, meta: Mapping[str, Any] | None = None,
                 unused: Iterable[str] = ()):
        """unused: dotted paths of `meta` the trials do not depend on (e.g. a weight of a map
        the planner does not read), left out when a resumed job's settings are compared."""
        self.root = Path(root)
        self.parts_dir = self.root / PARTS_DIR
        self.trials_path = self.root / TRIALS_FILE
        self._remove_stray_tmp()
        if meta is not None:
            self._check_meta(meta, tuple(unused))

    def _check_meta(self, meta: Mapping[str, Any], unused: tuple[str, ...] = ()) -> None:
        """Record `meta` on first use; afterwards raise ValueError naming a changed setting."""
        meta = json.loads(json.dumps(meta, sort_keys=True))  # the JSON view of it
        path = self.root / META_FILE
        if path.exists():
            before = json.loads(path.read_text())
            changes = setting_changes(before, meta, unused)
            if changes:
                changed = changes[0]
                raise ValueError(f"{self.root} holds trials of other settings ({changed}); "
                                 "resume with the same settings or use a new directory")
            return
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}{_TMP_MARK}{os.getpid()}")
        tmp.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)

    def _remove_stray_tmp(self) -> None:
        """Delete temporary files left by a writer that was killed (one writer per store)."""
        patterns = [self.root / f"{TRIALS_FILE}{_TMP_MARK}*",
                    self.root / f"{META_FILE}{_TMP_MARK}*",
                    self.parts_dir / f"part-*.parquet{_TMP_MARK}*"]
        for pattern in patterns:
            if pattern.parent.is_dir():
                for p in pattern.parent.glob(pattern.name):
                    p.unlink(missing_ok=True)

    def _part_paths(self) -> list[Path]:
        if not self.parts_dir.is_dir():
            return []
        return sorted(self.parts_dir.glob("part-*.parquet"))

    def read(self) -> pa.Table:
        """All trials, one row per scene_index, sorted by scene_index (see `read_file` for files
        written before a column of `ADDED_COLUMNS` existed)."""
        parts = self._part_paths()
        if parts:
            table = pa.concat_tables([read_file(p) for p in parts])
        elif self.trials_path.exists():  # e.g. a copied results directory without its parts
            table = read_file(self.trials_path)
        else:
            return SCHEMA.empty_table()
        return _dedupe(table)

    def done_indices(self) -> set[int]:
        """Scene indices that already have a trial (skip them when resuming)."""
        return set(self.read().column("scene_index").to_pylist())

    def variant(self) -> dict[str, str] | None:
        """The store's (domain, planner, predictor, backend), or None while it is empty."""
        table = self.read()
        if table.num_rows == 0:
            return None
        return {c: table.column(c)[0].as_py() for c in VARIANT_COLUMNS}

    def append(self, rows: Iterable[Mapping[str, Any]] | pa.Table) -> int:
        """Validate one batch of trials, write it as a new part, rewrite trials.parquet.

        Returns the number of rows written. Raises ValueError (naming the column) for rows that
        violate `SCHEMA`, for a scene index that is already stored, and for rows of another
        variant than the trials already in the store.
        """
        batch = validate_rows(rows)
        if batch.num_rows == 0:
            return 0
        existing = self.read()
        stored = set(existing.column("scene_index").to_pylist())
        indices = batch.column("scene_index").to_pylist()
        again = sorted(stored.intersection(indices))
        if again:
            raise ValueError(f"column 'scene_index': scene {again[0]} is already stored in "
                             f"{self.root}; skip done_indices() when resuming")
        reference = existing if existing.num_rows else batch
        for c in VARIANT_COLUMNS:
            values = set(batch.column(c).to_pylist()) | {reference.column(c)[0].as_py()}
            if len(values) > 1:
                raise ValueError(f"column {c!r}: one store holds one variant, got "
                                 f"{sorted(values)} for {self.root}")
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        _write_atomic(batch, self.parts_dir / _part_name(indices))
        self.consolidate()
        return batch.num_rows

    def consolidate(self) -> pa.Table:
        """Rewrite trials.parquet from the parts (atomically) and return the table."""
        table = self.read()
        if self._part_paths():
            _write_atomic(table, self.trials_path)
        return table
