"""Table I as the paper has it: its domains, planners, predictors and row order, the column
titles, caption and notes, the row labels, and the paper's values (`PAPER`)."""

from __future__ import annotations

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
CONTACT_TITLE = "Contact Est. (s)"
"""The localizer's seconds (the paper's Table II column): shown with --contact-column, and by
default for a backend with a physical contact pipeline (anything but `geometric`)."""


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


def domain_title(domain: str) -> str:
    return DOMAIN_TITLES.get(domain, domain.replace("_", " ").capitalize())


def is_bound(predictor: str) -> bool:
    """A predictor that reads the truth (`predictor=truth`): a bound, never a method row."""
    return predictor.startswith("truth")
