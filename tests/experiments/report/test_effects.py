"""The predictors' effect and the bounds, on hand-set cells."""

from dataclasses import replace as dataclasses_replace

from experiments.report import (
    Cell,
    effects,
    render_bounds,
    render_effects,
    render_latex,
    render_markdown,
)
from experiments.report.layout import table_rows


def _cell(iters, succ, total):
    return Cell(n=10, succ=succ, iters=iters, iters_success=None, plan=0.0, exec=0.0,
                pred=0.0, total=total)


def test_predictor_effect_against_the_same_planner_without_one():
    cells = {("chs", "none", "pipes"): _cell(10.0, 0.8, 300.0),
             ("chs", "cnn", "pipes"): _cell(4.0, 0.95, 150.0),
             ("cmax", "cnn", "pipes"): _cell(5.0, 0.7, 100.0)}  # no CMAX row to compare with
    effect = effects(cells)
    assert set(effect) == {("chs", "cnn", "pipes")}
    e = effect[("chs", "cnn", "pipes")]
    assert (e.iter_cut, round(e.succ_change, 9), e.total_ratio) == (2.5, 0.15, 2.0)
    md = render_effects(cells, paper=True)
    # the paper's CHS -> CHS + CNN on pipes: 11.15 / 5.76 iterations, 0.83 -> 1.00,
    # 347.14 / 200.22 s
    assert ("| Pipes (Valve Manipulation) | CHS + CNN | 2.50× (1.94×) | +0.15 (+0.17) "
            "| 2.00× (1.73×) |") in md
    assert "CMAX + CNN" not in md
    assert render_effects({("chs", "none", "pipes"): _cell(1.0, 1.0, 1.0)}) == ""
    assert "*Predictor effect.*" in render_markdown(cells, paper=True)


def test_bounds_are_never_rows_of_table_i_and_are_shown_apart():
    """`predictor=truth` rows: not in Table I, its effect table, LaTeX or plot; in the bounds'
    own table with their effect and expansions per plan (hand-set cells)."""
    base = dataclasses_replace(_cell(10.0, 0.8, 300.0), exp_per_plan=4000.0)
    bound = dataclasses_replace(_cell(4.0, 1.0, 120.0), exp_per_plan=2500.0)
    cells = {("chs", "none", "pipes"): base, ("chs", "truth-all", "pipes"): bound,
             ("chs", "cnn", "pipes"): _cell(8.0, 0.8, 250.0)}
    assert table_rows(cells, paper=False) == [("chs", "none"), ("chs", "cnn")]
    md = render_markdown(cells, paper=True)
    table_i = md.split("*Predictor effect.*")[0]
    assert "bound" not in table_i and "truth" not in render_latex(cells, paper=True)
    effect_table = md.split("*Predictor effect.*")[1].split("*Bounds.*")[0]
    assert "true occupancy" not in effect_table and "CHS + CNN" in effect_table
    assert ("| Pipes (Valve Manipulation) | CHS + true occupancy of every object (bound) | 10 | "
            "1.00 | +0.20 | 4.00 | 2.50× | 2,500 | 4,000 |") in md.split("*Bounds.*")[1]
    assert render_bounds({("chs", "none", "pipes"): base}) == ""

