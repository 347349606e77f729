"""Table I of the paper from trial tables: markdown, LaTeX (booktabs) and a figure.

    python -m experiments.tables DIR... [--out PATH] [--paper] [--backend NAME]
                                        [--plan-column plan_s|plan_wall_s]

Each DIR is searched recursively for job directories (those holding `trials.parquet` or the
store's part files, see `experiments.runner.store`); a sweep directory therefore brings all its jobs.
Trials are grouped by (planner, predictor, domain) and shown in the paper's row order (CHS,
CHS + CNN, CHS + Diffusion, CMAX, ..., Ŵ + Diffusion) with a Pipes and a Shelf block of
Succ. Rate, Num Iter., Iter. (succ.) (the mean over successful trials only; not in the paper),
Plan/Exec/Pred/Total (s) and n. `--paper` puts the paper's value in parentheses beside each of
ours (and lists all nine rows). `--plan-column` picks the trial column that Plan (s) shows (see
`PLAN_NOTES`). Under the table a settings note lists the budgets and settings of the jobs (from
their `store_meta.json`, see `settings_note`) and, in the markdown, each predictor's effect
against the same planner without one (`effects`). Writes `<out>.md`, `<out>.tex` and `<out>.png`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from experiments.runner.store import META_FILE, PARTS_DIR, TRIALS_FILE, TrialStore

DOMAINS = ("pipes", "shelf")
DOMAIN_TITLES = {"pipes": "Pipes (Valve Manipulation)", "shelf": "Shelf (Object Retrieval)"}
PLANNERS = ("chs", "cmax", "wunknown")
PREDICTORS = ("none", "cnn", "diffusion")
ROWS = tuple((p, q) for p in PLANNERS for q in PREDICTORS)
"""(planner, predictor) in the paper's row order."""

METRICS = ("succ", "iters", "iters_success", "plan", "exec", "pred", "total")
METRIC_TITLES = ("Succ. Rate", "Num Iter.", "Iter. (succ.)", "Plan (s)", "Exec (s)", "Pred (s)",
                 "Total (s)")
PAPER_METRICS = ("succ", "iters", "plan", "exec", "pred", "total")
"""The metrics of each `PAPER` tuple, in its order (the paper has no iters_success)."""
_COLUMN_OF = {"succ": "success", "iters": "num_iters", "plan": "plan_s", "exec": "exec_s",
              "pred": "pred_s", "contact": "contact_s", "total": "total_s"}
CONTACT_TITLE = "Contact Est. (s)"
"""The localizer's seconds (the paper's Table II column): shown with --contact-column, and by
default for a backend with a physical contact pipeline (anything but `geometric`)."""


def shows_contact(table) -> bool:
    """Whether Contact Est. (s) is shown by default: a backend other than geometric ran."""
    return set(table.column("backend").to_pylist()) != {"geometric"}


def metrics(contact: bool = False) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(metric keys, titles) of one domain block; `contact` adds Contact Est. before Total."""
    if not contact:
        return METRICS, METRIC_TITLES
    return METRICS[:-1] + ("contact", "total"), METRIC_TITLES[:-1] + (CONTACT_TITLE, "Total (s)")

PLAN_NOTES = {
    "plan_s": "Plan (s) shows plan_s: the wall time of each batched plan call divided among the "
              "scenes active in it. The per-trial latency (the summed wall time of the plan "
              "calls a trial took part in) is plan_wall_s.",
    "plan_wall_s": "Plan (s) shows plan_wall_s: per trial, the summed wall time of the batched "
                   "plan calls it took part in (what a user waits). plan_s divides each call's "
                   "time among the active scenes instead, and Total (s) counts plan_s.",
}
"""The note under the table for each column that Plan (s) can show (`--plan-column`)."""

# Paper Table I (simulation, 200 scenes per domain): succ, iters, plan, exec, pred, total.
PAPER_N = 200
PAPER = {
    ("chs", "none"): {"pipes": (0.83, 11.15, 0.48, 346.66, 0, 347.14),
                      "shelf": (0.52, 10.69, 12.55, 309.47, 0, 322.02)},
    ("chs", "cnn"): {"pipes": (1.00, 5.76, 2.41, 195.97, 1.84, 200.22),
                     "shelf": (0.94, 4.20, 11.22, 135.56, 1.55, 148.34)},
    ("chs", "diffusion"): {"pipes": (0.97, 4.95, 1.52, 191.94, 97.64, 291.10),
                           "shelf": (0.91, 4.15, 13.39, 141.98, 80.1, 240.53)},
    ("cmax", "none"): {"pipes": (0.57, 13.14, 16.03, 408.29, 0, 424.31),
                       "shelf": (0.33, 13.88, 12.38, 380.32, 0, 392.69)},
    ("cmax", "cnn"): {"pipes": (0.86, 6.14, 11.48, 237.82, 1.96, 251.26),
                      "shelf": (0.73, 4.11, 9.91, 141.47, 1.56, 152.95)},
    ("cmax", "diffusion"): {"pipes": (0.78, 5.93, 11.63, 184.34, 116.96, 312.94),
                            "shelf": (0.66, 5.67, 15.5, 180.9, 100.93, 303.66)},
    ("wunknown", "none"): {"pipes": (0.59, 10.95, 0.13, 333.57, 0, 333.70),
                           "shelf": (0.47, 12.83, 18.54, 346.62, 0, 365.16)},
    ("wunknown", "cnn"): {"pipes": (0.82, 5.86, 1.51, 192.02, 1.87, 195.41),
                          "shelf": (0.89, 5.08, 14.20, 168.53, 1.42, 184.15)},
    ("wunknown", "diffusion"): {"pipes": (0.79, 5.04, 1.46, 187.82, 99.30, 288.59),
                                "shelf": (0.81, 4.81, 16.32, 159.97, 89.34, 271.25)},
}

CAPTION = (
    "Comparison of planners in simulation (blindjax reproduction of Table I). Each cell is the "
    "mean over all n trials of that planner, predictor and domain; failed trials are included "
    "in every column but Iter. (succ.): they count 0 in Succ. Rate, and Num Iter. and the times "
    "include the iterations and seconds they used before failing. Iter. (succ.) is the mean "
    "Num Iter. of the successful trials alone (– where none succeeded; the paper does not "
    "report it). Times are cumulative seconds per trial. "
    "Pred (s) comes from batched runs: the wall time of each batched prediction step is divided "
    "equally among the scenes still active in it; the note below the table says what Plan (s) "
    "shows. Exec (s) is the execution time reported by the backend; Total (s) is the trial's "
    "recorded total time."
)
PAPER_NOTE = "Values in parentheses are the paper's (200 scenes per domain)."

_PLANNER_LABEL = {"chs": "CHS", "cmax": "CMAX", "wunknown": "Ŵ", "freespace": "Free space"}
_PREDICTOR_LABEL = {"cnn": " + CNN", "diffusion": " + Diffusion",
                    "truth-interacted": " + true occupancy of the touched objects (bound)",
                    "truth-all": " + true occupancy of every object (bound)"}


def label(planner: str, predictor: str) -> str:
    """Row label as in the paper: 'CHS', 'CHS + CNN', 'Ŵ (no pred)', 'Ŵ + Diffusion'."""
    base = _PLANNER_LABEL.get(planner, planner)
    if predictor == "none":
        return base + (" (no pred)" if planner == "wunknown" else "")
    return base + _PREDICTOR_LABEL.get(predictor, f" + {predictor}")


def _latex_label(planner: str, predictor: str) -> str:
    return label(planner, predictor).replace("Ŵ", r"$\hat{W}_{\text{unknown}}$")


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


# --------------------------------------------------------------------------------------------
# Reading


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


# --------------------------------------------------------------------------------------------
# Summary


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


def table_domains(cells) -> tuple[str, ...]:
    """The column groups: the paper's two domains, then any other domain in `cells` (a user's
    own, `domain=module:ATTR`)."""
    return DOMAINS + tuple(sorted({d for _, _, d in cells} - set(DOMAINS)))


def domain_title(domain: str) -> str:
    return DOMAIN_TITLES.get(domain, domain.replace("_", " ").capitalize())


def is_bound(predictor: str) -> bool:
    """A predictor that reads the truth (`predictor=truth`): a bound, never a method row."""
    return predictor.startswith("truth")


def _rows(cells, paper: bool) -> list[tuple[str, str]]:
    """Table I's rows: the paper's order, then other methods; bounds are never among them."""
    present = {(p, q) for p, q, _ in cells if not is_bound(q)}
    rows = [r for r in ROWS if paper or r in present]
    rows += sorted(present - set(ROWS))  # variants the paper does not have go last
    return rows


def _fmt(value: float | None) -> str:
    return "–" if value is None or math.isnan(value) else f"{value:.2f}"


def _block(cells, row, domain, paper: bool, contact: bool = False) -> list[str]:
    cell = cells.get((*row, domain))
    ref = PAPER.get(row, {}).get(domain) if paper else None
    ref = dict(zip(PAPER_METRICS, ref)) if ref is not None else {}
    out = []
    for m in metrics(contact)[0]:
        s = _fmt(getattr(cell, m) if cell else None)
        if m in ref:
            s += f" ({_fmt(float(ref[m]))})"
        out.append(s)
    n = str(cell.n) if cell else "0"
    if ref:
        n += f" ({PAPER_N})"
    return out + [n]


# --------------------------------------------------------------------------------------------
# Settings note: the budgets and settings of the jobs, from their store_meta.json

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


def job_settings(meta: dict | None, planner: str) -> dict[str, str]:
    """{title: text} of one job's settings; NOT_RECORDED where `meta` lacks them."""
    specs = SETTINGS + (CMAX_SETTINGS if planner == "cmax" else ())
    return {title: render(meta or {}) for title, render in specs}


def settings_note(table: pa.Table,
                  backend: str | None = None) -> list[tuple[str, list[tuple[str, str]]]]:
    """[(label, [(title, text), ...]), ...]: first ("All rows", the settings every job shares),
    then per row (planner, predictor, domain) the settings its jobs do not share with all
    (values of several jobs of one row joined by ' / '). `table` is `load_trials`'s (its
    `source` column names the job directories); `backend` selects trials as in `summarize`.
    """
    table = select_backend(table, backend)
    columns = ("source", "planner", "predictor", "domain")
    jobs = sorted(set(zip(*(table.column(c).to_pylist() for c in columns))))
    per_row: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for source, *row in jobs:
        per_row.setdefault(tuple(row), []).append(job_settings(read_meta(source), row[0]))
    titles = [t for t, _ in SETTINGS + CMAX_SETTINGS]
    values = {t: {s[t] for js in per_row.values() for s in js if t in s} for t in titles}
    shared = [(t, next(iter(values[t]))) for t in titles if len(values[t]) == 1]
    note = [("All rows", shared)] if shared else []
    order = {(*r, d): i for i, (r, d) in enumerate((r, d) for r in ROWS for d in DOMAINS)}
    for row in sorted(per_row, key=lambda r: (order.get(r, len(order)), r)):
        differing = [(t, " / ".join(sorted({s[t] for s in per_row[row] if t in s})))
                     for t in titles if len(values[t]) > 1 and t in per_row[row][0]]
        if differing:
            note.append((f"{label(*row[:2])}, {row[2].capitalize()}", differing))
    return note


# --------------------------------------------------------------------------------------------
# Rendering


def _settings_items(settings) -> list[tuple[str, str]]:
    """(label, '<title>: <text>; ...') per entry of a `settings_note`."""
    return [(name, "; ".join(f"{t}: {v}" for t, v in items)) for name, items in settings]


def render_markdown(cells, paper: bool = False, plan_column: str = "plan_s",
                    settings=None, contact: bool = False) -> str:
    """The table, its caption and notes; `settings` (a `settings_note`) adds the settings,
    `contact` the Contact Est. (s) column."""
    titles, domains = metrics(contact)[1], table_domains(cells)
    head = ["Planner"]
    for d in domains:
        head += [f"{d.replace('_', ' ').capitalize()}: {titles[0]}", *titles[1:], "n"]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "---|" + "---:|" * (len(head) - 1)]
    for row in _rows(cells, paper):
        vals = [label(*row)]
        for d in domains:
            vals += _block(cells, row, d, paper, contact)
        lines.append("| " + " | ".join(vals) + " |")
    caption = CAPTION + (" " + PAPER_NOTE if paper else "")
    md = ("**Table I.** " + caption + "\n\n" + "\n".join(lines) + "\n\n"
          + "*Note:* " + PLAN_NOTES[plan_column] + "\n")
    effect = render_effects(cells, paper)
    if effect:
        md += "\n" + effect
    bounds = render_bounds(cells)
    if bounds:
        md += "\n" + bounds
    if settings:
        md += "\n*Settings:*\n\n" + "".join(f"- **{name}:** {text}\n"
                                               for name, text in _settings_items(settings))
    return md


# --------------------------------------------------------------------------------------------
# The predictors' effect: each predictor row against the same planner without a predictor

EFFECT_NOTE = (
    "Each predictor against the same planner and domain without one: iterations cut = Num Iter. "
    "without / with, Δ success = Succ. Rate with − without, total ratio = Total (s) without / "
    "with (above 1: faster with the predictor).")


@dataclass(frozen=True)
class Effect:
    iter_cut: float
    succ_change: float
    total_ratio: float


def _effect(base, with_pred) -> Effect:
    ratio = lambda a, b: a / b if b > 0 else math.nan  # noqa: E731
    return Effect(iter_cut=ratio(base[0], with_pred[0]), succ_change=with_pred[1] - base[1],
                  total_ratio=ratio(base[2], with_pred[2]))


def effects(cells, paper: bool = False) -> dict[tuple[str, str, str], Effect]:
    """{(planner, predictor, domain): Effect} of every predictor cell whose planner has a
    predictor-free cell in the same domain; `paper`: the same from the paper's Table I."""
    if paper:
        named = {(*row, d): dict(zip(PAPER_METRICS, v)) for row, by in PAPER.items()
                 for d, v in by.items()}
        cells = {k: (v["iters"], v["succ"], v["total"]) for k, v in named.items()}
    else:
        cells = {k: (c.iters, c.succ, c.total) for k, c in cells.items()}
    return {(p, q, d): _effect(cells[(p, "none", d)], v) for (p, q, d), v in cells.items()
            if q != "none" and (p, "none", d) in cells}


def render_effects(cells, paper: bool = False) -> str:
    """A markdown table of `effects` (the paper's in parentheses with `paper`); '' if none."""
    ours, ref = effects(cells), effects(cells, paper=True) if paper else {}
    if not ours:
        return ""
    fmt = {"iter_cut": "{:.2f}×", "succ_change": "{:+.2f}", "total_ratio": "{:.2f}×"}
    lines = ["| Domain | Planner + predictor | Iterations cut | Δ success | Total ratio |",
             "|---|---|---:|---:|---:|"]
    for domain in table_domains(cells):
        for row in _rows(cells, paper=False):
            e = ours.get((*row, domain))
            if e is None:
                continue
            vals = []
            for field, f in fmt.items():
                v = getattr(e, field)
                text = "–" if math.isnan(v) else f.format(v)
                if (*row, domain) in ref:
                    text += " (" + f.format(getattr(ref[(*row, domain)], field)) + ")"
                vals.append(text)
            lines.append(f"| {domain_title(domain)} | {label(*row)} | " + " | ".join(vals) + " |")
    return "*Predictor effect.* " + EFFECT_NOTE + "\n\n" + "\n".join(lines) + "\n"


BOUND_NOTE = (
    "Bounds, not methods: the planner given the scene's true occupancy of the unknown region as "
    "its predictor (`predictor=truth`: the objects touched so far, what the learned models are "
    "trained to predict, or every object), against the same planner without a predictor on the "
    "same trials' scenes; Exp./plan = expansions over plan calls.")


def render_bounds(cells) -> str:
    """A markdown table of the bound rows (`is_bound`) and their effect; '' if none."""
    ours = effects(cells)
    lines = ["| Domain | Planner + bound | n | Succ. Rate | Δ success | Num Iter. | Iterations cut "
             "| Exp./plan | Exp./plan without |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for (p, q, d), c in sorted(cells.items(), key=lambda kv: (kv[0][2], kv[0][0], kv[0][1])):
        if not is_bound(q):
            continue
        e, base = ours.get((p, q, d)), cells.get((p, "none", d))
        f = lambda v, s: "–" if v is None or math.isnan(v) else s.format(v)  # noqa: E731
        lines.append(
            f"| {domain_title(d)} | {label(p, q)} | {c.n} | {c.succ:.2f} | "
            f"{f(e and e.succ_change, '{:+.2f}')} | {c.iters:.2f} | "
            f"{f(e and e.iter_cut, '{:.2f}×')} | {f(c.exp_per_plan, '{:,.0f}')} | "
            f"{f(base and base.exp_per_plan, '{:,.0f}')} |")
    if len(lines) == 2:
        return ""
    return "*Bounds.* " + BOUND_NOTE + "\n\n" + "\n".join(lines) + "\n"


_LATEX_CHARS = {"\\": r"\textbackslash{}", "%": r"\%", "&": r"\&", "_": r"\_", "#": r"\#",
                "$": r"\$", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                "^": r"\textasciicircum{}", "–": "--", "Ŵ": r"$\hat{W}_{\text{unknown}}$"}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX_CHARS.get(char, char) for char in text)


def render_latex(cells, paper: bool = False, plan_column: str = "plan_s",
                 settings=None, contact: bool = False) -> str:
    titles, domains = metrics(contact)[1], table_domains(cells)
    k = len(titles) + 1  # columns per domain block, n included
    spec = "l" + "|".join(["r" * k] * len(domains))
    lines = [
        r"% Requires \usepackage{booktabs,amsmath}.",
        r"\begin{table*}[t]",
        r"\centering",
        r"\caption{" + _latex_escape(CAPTION + (" " + PAPER_NOTE if paper else "")) + "}",
        r"\label{tab:table1}",
        r"\begin{tabular}{" + spec + "}",
        r"\toprule",
        " & ".join([""] + [rf"\multicolumn{{{k}}}{{c}}{{\textbf{{{domain_title(d)}}}}}"
                           for d in domains]) + r" \\",
        "".join(rf"\cmidrule(lr){{{2 + i * k}-{1 + (i + 1) * k}}}" for i in range(len(domains))),
        " & ".join([r"\textbf{Planner}"]
                   + [*map(_latex_escape, titles), "$n$"] * len(domains))
        + r" \\",
        r"\midrule",
    ]
    previous = None
    for row in _rows(cells, paper):
        if previous is not None and row[0] != previous:
            lines.append(r"\midrule")
        previous = row[0]
        vals = [_latex_label(*row)]
        for d in domains:
            vals += [v.replace("–", "--") for v in _block(cells, row, d, paper, contact)]
        lines.append(" & ".join(vals) + r" \\")
    note = _latex_escape(PLAN_NOTES[plan_column])
    lines += [r"\bottomrule", r"\end{tabular}",
              r"\par\smallskip{\footnotesize Note: " + note + "}"]
    if settings:
        items = [rf"\textit{{{_latex_escape(name)}:}} {_latex_escape(text)}"
                 for name, text in _settings_items(settings)]
        lines.append(r"\par{\footnotesize Settings. " + r" \newline ".join(items) + "}")
    lines.append(r"\end{table*}")
    return "\n".join(lines) + "\n"


def plot(cells, path: str | Path, paper: bool = False) -> None:
    """Stacked bars of plan/exec/pred seconds per variant, one panel per domain (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, domains = _rows(cells, paper=False), table_domains(cells)
    width = len(domains) * (1.5 + 0.7 * len(rows))
    fig, axes = plt.subplots(1, len(domains), figsize=(width, 4.5), sharey=True, squeeze=False)
    stages = (("plan", "Plan", "tab:blue"), ("exec", "Exec", "tab:orange"),
              ("pred", "Pred", "tab:green"))
    x = np.arange(len(rows))
    for ax, domain in zip(axes[0], domains):
        bottom = np.zeros(len(rows))
        for metric, name, color in stages:
            h = np.array([getattr(cells[(*r, domain)], metric) if (*r, domain) in cells
                          else 0.0 for r in rows])
            ax.bar(x, h, bottom=bottom, color=color, label=name, width=0.7)
            bottom += h
        for i, r in enumerate(rows):
            if (*r, domain) not in cells:
                ax.text(i, 0, "no trials", ha="center", va="bottom", rotation=90, fontsize=8)
        if paper:
            ref = [PAPER.get(r, {}).get(domain) for r in rows]
            xs = [i for i, v in enumerate(ref) if v is not None]
            ax.scatter(xs, [ref[i][5] for i in xs], marker="_", s=400, color="black",
                       label="Paper total", zorder=3)
        ax.set_title(domain_title(domain))
        ax.set_xticks(x, [label(*r) for r in rows], rotation=30, ha="right")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("Mean time per trial (s)")
    handles, labels = axes[0][-1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.94))  # the legend sits above the panels, clear of bars
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)


# --------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.tables", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dirs", nargs="+", metavar="DIR",
                        help="job or sweep directories (searched recursively)")
    parser.add_argument("--out", default=None,
                        help="output path without suffix; writes .md, .tex and .png (default: "
                             "DIR/table1 of the first DIR, so the shipped results/tables/table1 "
                             "changes only when named)")
    parser.add_argument("--paper", action="store_true",
                        help="show the paper's value in parentheses beside each of ours")
    parser.add_argument("--backend", default=None,
                        help="keep only trials of this backend (needed if several are present)")
    parser.add_argument("--plan-column", choices=tuple(PLAN_NOTES), default="plan_s",
                        help="trial column shown as Plan (s): plan_s (batched plan time divided "
                             "among the active scenes, default) or plan_wall_s (per-trial "
                             "latency; only in tables that record it)")
    parser.add_argument("--contact-column", action=argparse.BooleanOptionalAction, default=None,
                        help="show Contact Est. (s), the localizer's time (default: only for a "
                             "backend other than geometric)")
    args = parser.parse_args(argv)
    try:
        table = load_trials(args.dirs)
        contact = args.contact_column
        if contact is None:
            contact = shows_contact(select_backend(table, args.backend))
        cells = summarize(table, backend=args.backend, plan_column=args.plan_column)
        settings = settings_note(table, backend=args.backend)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    out = Path(args.out) if args.out else Path(args.dirs[0]) / "table1"
    paths = write(cells, out, paper=args.paper, plan_column=args.plan_column, settings=settings,
                  contact=contact)
    print(render_markdown(cells, paper=args.paper, plan_column=args.plan_column,
                          settings=settings, contact=contact))
    print("wrote " + ", ".join(map(str, paths)))
    return 0


def write(cells, out: Path, paper: bool = False, plan_column: str = "plan_s",
          settings=None, contact: bool = False) -> tuple[Path, Path, Path]:
    """Write `<out>.md`, `<out>.tex` and `<out>.png` (parents created); returns the paths.
    `settings` (a `settings_note`) adds the settings note to the .md and .tex."""
    md_path, tex_path, png_path = (out.parent / (out.name + s) for s in (".md", ".tex", ".png"))
    out.parent.mkdir(parents=True, exist_ok=True)
    options = {"paper": paper, "plan_column": plan_column, "settings": settings,
               "contact": contact}
    md_path.write_text(render_markdown(cells, **options), encoding="utf-8")
    tex_path.write_text(render_latex(cells, **options), encoding="utf-8")
    plot(cells, png_path, paper=paper)
    return md_path, tex_path, png_path


if __name__ == "__main__":
    raise SystemExit(main())
