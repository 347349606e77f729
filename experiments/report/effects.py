"""The predictors' effect: each predictor row against the same planner without a predictor
(`effects`, `render_effects`), and the bound rows' own table (`render_bounds`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from experiments.report.layout import table_domains, table_rows
from experiments.report.paper import PAPER, PAPER_METRICS, domain_title, is_bound, label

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
        for row in table_rows(cells, paper=False):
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
