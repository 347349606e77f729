"""The settings note: the budgets and settings of the jobs, from their store_meta.json."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pyarrow as pa

from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy.kinds import KINDS
from experiments.report.load import select_backend
from experiments.report.paper import DOMAINS, ROWS, label
from experiments.runner.store import META_FILE

NOT_RECORDED = "not recorded"
_MISSING = object()


def _get(meta, *paths):
    """The value at the first dotted path that `meta` holds (e.g. "loop.pop_batch"), else
    _MISSING. Later paths are where the older, flatter store_meta.json layout kept the value."""
    for path in paths:
        node = meta
        for key in path.split("."):
            if not isinstance(node, dict) or key not in node:
                break
            node = node[key]
        else:
            return node
    return _MISSING


def _text(value, unit: str = "") -> str:
    if value is _MISSING:
        return NOT_RECORDED
    if isinstance(value, float):
        return f"{value:g}{unit}"
    return f"{value}{unit}"


def _count(n: int) -> str:
    """200000 -> '2e5'; numbers that three significant digits do not give exactly stay whole."""
    mantissa, exponent = f"{n:.2e}".split("e")
    if int(exponent) >= 4 and float(f"{n:.2e}") == n:
        return mantissa.rstrip("0").rstrip(".") + "e" + str(int(exponent))
    return str(n)


def _plan_budget(meta) -> str:
    expansions = _get(meta, "loop.search.max_expansions", "loop.plan_max_expansions")
    if isinstance(expansions, int):
        return f"{_count(expansions)} expansions per plan call (deterministic)"
    # No expansion budget (null, or a meta from before the option existed): the wall clock.
    timeout = _get(meta, "loop.search.timeout_s", "loop.plan_timeout_s")
    return NOT_RECORDED if timeout is _MISSING else f"wall clock {_text(timeout)} s"


def _contact_mark(meta) -> str:
    mark = _get(meta, "loop.contact_mark")
    if mark != "estimate":
        return _text(mark)
    return f"estimate (radius {_text(_get(meta, 'loop.contact_mark_radius_m'), ' m')})"


def _named(name_path: str, detail: str, *paths: str, unit: str = ""):
    """'<name> (<detail> <value>)', the detail left out where the meta has none."""
    def render(meta) -> str:
        value = _get(meta, *paths)
        name = _text(_get(meta, name_path))
        return name if value is _MISSING else f"{name} ({detail} {_text(value, unit)})"
    return render


def _at(*paths: str, unit: str = ""):
    return lambda meta: _text(_get(meta, *paths), unit)


SETTINGS = (
    ("plan budget", _plan_budget),
    ("pop_batch", _at("loop.search.pop_batch", "loop.pop_batch", "planner.pop_batch")),
    ("capacity", _at("loop.search.capacity", "loop.capacity", "planner.capacity")),
    ("compact_to", _at("loop.search.compact_to", "loop.compact_to")),
    ("contact mark", _contact_mark),
    ("first_link", _at("loop.first_link")),
    ("backend", _named("backend.name", "timing", "backend.config.timing")),
    ("contact", _named("contact.name", "noise", "contact.config.noise_m",
                       "backend.contact_noise_m", unit=" m")),
)
"""(title, meta -> text) of the settings the note lists for every job."""
CMAX_SETTINGS = (
    ("CMAX delta", _at("planner.config.cmax_delta", "loop.cost.cmax_delta", "planner.cmax_delta")),
    ("CMAX metric", _at("planner.config.cmax_metric", "loop.cost.cmax_metric")),
    ("CMAX cost", _at("planner.config.cmax_cost", "loop.cost.cmax_cost")),
)
"""Settings the note lists for the jobs of CMAX rows only."""


@functools.cache
def _shipped_digest(kind: str, domain: str) -> str | None:
    try:
        return ckpt.weights_digest(ckpt.shipped_path(kind, domain))
    except ckpt.CheckpointError:
        return None


def _weights(meta) -> str:
    """The weights' digest (12 digits) and whether they are the ones shipped now."""
    digest = _get(meta, "predictor.weights_sha256")
    if not isinstance(digest, str):
        return NOT_RECORDED
    kind, domain = _get(meta, "predictor.name"), _get(meta, "domain")
    shipped = _shipped_digest(kind, domain) if isinstance(domain, str) else None
    if shipped == digest:
        return f"{digest[:12]} (shipped)"
    return f"{digest[:12]} (not the shipped {kind}/{domain}" + (
        f", {shipped[:12]})" if shipped else ")")


PREDICTOR_SETTINGS = (
    ("β (c_W weight)", _at("planner.config.beta", "loop.cost.beta")),
)
"""Settings the note lists for the jobs of rows with a predictor."""
LEARNED_SETTINGS = (("weights", _weights),)
"""... and of rows with a learned one (`occupancy.kinds`)."""


def read_meta(job: Path) -> dict | None:
    """The job's store_meta.json (None if it has none)."""
    path = Path(job) / META_FILE
    if not path.exists():
        return None
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}); repair or delete it") from e
    if not isinstance(meta, dict):
        raise ValueError(f"{path} must hold a JSON object of settings, not {type(meta).__name__}")
    return meta


def job_settings(meta: dict | None, planner: str, predictor: str = "none") -> dict[str, str]:
    """{title: text} of one job's settings; NOT_RECORDED where `meta` lacks them."""
    specs = (SETTINGS + (CMAX_SETTINGS if planner == "cmax" else ())
             + (PREDICTOR_SETTINGS if predictor != "none" else ())
             + (LEARNED_SETTINGS if predictor in KINDS else ()))
    return {title: render(meta or {}) for title, render in specs}


GROUPS = (("All rows", SETTINGS), ("All CMAX rows", CMAX_SETTINGS),
          ("All rows with a predictor", PREDICTOR_SETTINGS),
          ("All rows with a learned predictor", LEARNED_SETTINGS))
"""(label of the settings every job holding them shares, their settings)."""


def settings_note(table: pa.Table,
                  backend: str | None = None) -> list[tuple[str, list[tuple[str, str]]]]:
    """[(label, [(title, text), ...]), ...]: first the settings every job shares ("All rows"),
    those every CMAX job, every job with a predictor or with a learned one shares, under a
    group's label ("All rows" too where every row holds them), then per row (planner,
    predictor, domain) the settings its jobs do not share with all (values of several jobs of
    one row joined by ' / '). `table` is `load_trials`'s (its `source` column names the job
    directories); `backend` selects trials as in `summarize`.
    """
    table = select_backend(table, backend)
    columns = ("source", "planner", "predictor", "domain")
    jobs = sorted(set(zip(*(table.column(c).to_pylist() for c in columns))))
    per_row: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for source, *row in jobs:
        per_row.setdefault(tuple(row), []).append(
            job_settings(read_meta(source), row[0], row[1]))
    titles = [t for _, specs in GROUPS for t, _ in specs]
    values = {t: {s[t] for js in per_row.values() for s in js if t in s} for t in titles}
    holds_all = {t: all(t in s for js in per_row.values() for s in js) for t in titles}
    shared: dict[str, list[tuple[str, str]]] = {}
    for group, specs in GROUPS:
        for t, _ in specs:
            if len(values[t]) == 1:
                where = "All rows" if holds_all[t] else group
                shared.setdefault(where, []).append((t, next(iter(values[t]))))
    note = [(group, shared[group]) for group, _ in GROUPS if group in shared]
    order = {(*r, d): i for i, (r, d) in enumerate((r, d) for r in ROWS for d in DOMAINS)}
    for row in sorted(per_row, key=lambda r: (order.get(r, len(order)), r)):
        differing = [(t, " / ".join(sorted({s[t] for s in per_row[row] if t in s})))
                     for t in titles if len(values[t]) > 1 and t in per_row[row][0]]
        if differing:
            note.append((f"{label(*row[:2])}, {row[2].capitalize()}", differing))
    return note


def settings_items(settings) -> list[tuple[str, str]]:
    """(label, '<title>: <text>; ...') per entry of a `settings_note`."""
    return [(name, "; ".join(f"{t}: {v}" for t, v in items)) for name, items in settings]
