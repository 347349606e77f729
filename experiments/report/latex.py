"""Table I in LaTeX (booktabs)."""

from __future__ import annotations

from experiments.report.layout import domain_block, table_domains, table_rows
from experiments.report.paper import CAPTION, PAPER_NOTE, PLAN_NOTES, domain_title, label, metrics
from experiments.report.settings import settings_items

_LATEX_CHARS = {"\\": r"\textbackslash{}", "%": r"\%", "&": r"\&", "_": r"\_", "#": r"\#",
                "$": r"\$", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                "^": r"\textasciicircum{}", "–": "--", "Ŵ": r"$\hat{W}_{\text{unknown}}$"}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX_CHARS.get(char, char) for char in text)


def _latex_label(planner: str, predictor: str) -> str:
    return label(planner, predictor).replace("Ŵ", r"$\hat{W}_{\text{unknown}}$")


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
    for row in table_rows(cells, paper):
        if previous is not None and row[0] != previous:
            lines.append(r"\midrule")
        previous = row[0]
        vals = [_latex_label(*row)]
        for d in domains:
            vals += [v.replace("–", "--") for v in domain_block(cells, row, d, paper, contact)]
        lines.append(" & ".join(vals) + r" \\")
    note = _latex_escape(PLAN_NOTES[plan_column])
    lines += [r"\bottomrule", r"\end{tabular}",
              r"\par\smallskip{\footnotesize Note: " + note + "}"]
    if settings:
        items = [rf"\textit{{{_latex_escape(name)}:}} {_latex_escape(text)}"
                 for name, text in settings_items(settings)]
        lines.append(r"\par{\footnotesize Settings. " + r" \newline ".join(items) + "}")
    lines.append(r"\end{table*}")
    return "\n".join(lines) + "\n"
