"""Table I in LaTeX, on the synthetic trials."""

from experiments.report import load_trials, render_latex, summarize


def test_latex_booktabs(sweep):
    tex = render_latex(summarize(load_trials([sweep])))
    for piece in (r"\toprule", r"\cmidrule(lr){2-9}\cmidrule(lr){10-17}", r"\bottomrule",
                  r"\begin{tabular}{lrrrrrrrr|rrrrrrrr}",
                  r"\multicolumn{8}{c}{\textbf{Pipes (Valve Manipulation)}}",
                  r"& Num Iter. & Iter. (succ.) & Plan (s) &", r"& Total (s) & $n$ \\"):
        assert piece in tex
    rows = [line for line in tex.splitlines() if line.endswith(r"\\") and "&" in line][2:]
    assert rows[0] == r"CHS & 0.75 & 8.00 & 4.00 & 2.00 & 250.00 & 0.00 & 252.00 & 4 & -- & -- " \
                      r"& -- & -- & -- & -- & -- & 0 \\"
    assert rows[2].startswith(r"$\hat{W}_{\text{unknown}}$ (no pred) & 1.00")
    # a rule between planner families, as in the paper
    assert tex.count(r"\midrule") == 1 + 2
    assert (r"\end{tabular}" + "\n" + r"\par\smallskip{\footnotesize Note: Plan (s) shows "
            r"plan\_s: ") in tex
    assert r"is plan\_wall\_s.}" + "\n" + r"\end{table*}" in tex

