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
`experiments.report.PLAN_NOTES`). Under the table a settings note lists the budgets and settings of the jobs (from
their `store_meta.json`, see `experiments.report.settings`) and, in the markdown, each predictor's effect
against the same planner without one (`experiments.report.effects`). Writes `<out>.md`, `<out>.tex` and `<out>.png`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from experiments.report import (
    PLAN_NOTES,
    load_trials,
    render_markdown,
    select_backend,
    settings_note,
    shows_contact,
    summarize,
    write,
)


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


if __name__ == "__main__":
    raise SystemExit(main())
