"""Table I in markdown: the table, its caption and notes, the predictors' effect, the bounds
and the settings note."""

from __future__ import annotations

from experiments.report.effects import render_bounds, render_effects
from experiments.report.layout import domain_block, table_domains, table_rows
from experiments.report.paper import CAPTION, PAPER_NOTE, PLAN_NOTES, label, metrics
from experiments.report.settings import settings_items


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
    for row in table_rows(cells, paper):
        vals = [label(*row)]
        for d in domains:
            vals += domain_block(cells, row, d, paper, contact)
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
                                               for name, text in settings_items(settings))
    return md
