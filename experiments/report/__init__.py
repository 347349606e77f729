"""Table I of the paper from trial tables, as a library (its command line is
`experiments.tables`): `paper` holds the paper's rows, column titles, caption, notes, labels and
values; `load` reads the trials of job directories and summarizes them into one `Cell` per
(planner, predictor, domain); `settings` builds the note of the jobs' budgets and settings from
their store_meta.json; `layout` picks the rows and column groups a table shows; `effects`
compares each predictor with the same planner without one (and tabulates the bounds);
`markdown`, `latex` and `figure` render the cells; `files` writes all three beside each other."""

from experiments.report.effects import Effect, effects, render_bounds, render_effects
from experiments.report.figure import plot
from experiments.report.files import write
from experiments.report.latex import render_latex
from experiments.report.load import (
    Cell,
    find_job_dirs,
    load_trials,
    select_backend,
    shows_contact,
    summarize,
)
from experiments.report.markdown import render_markdown
from experiments.report.paper import PAPER, PAPER_N, PLAN_NOTES, ROWS, label
from experiments.report.settings import settings_note

__all__ = [
    "PAPER", "PAPER_N", "PLAN_NOTES", "ROWS", "Cell", "Effect", "effects", "find_job_dirs",
    "label", "load_trials", "plot", "render_bounds", "render_effects", "render_latex",
    "render_markdown", "select_backend", "settings_note", "shows_contact", "summarize", "write",
]
