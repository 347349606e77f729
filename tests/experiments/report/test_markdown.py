"""Table I in markdown, on the synthetic trials."""

import pytest

from experiments.report import load_trials, render_latex, render_markdown, summarize


def test_contact_column_shows_the_localizer_time_before_total(sweep):
    cells = summarize(load_trials([sweep]))
    # contact_s = 0.5 (iters - 1) per trial: CHS pipes (2 + 4 + 19 + 3) / 4 * 0.5 = 3.5
    assert cells[("chs", "none", "pipes")].contact == pytest.approx(3.5)
    md = render_markdown(cells, contact=True)
    head, _, chs = [line for line in md.splitlines() if line.startswith("|")][:3]
    assert "| Pred (s) | Contact Est. (s) | Total (s) | n | Shelf:" in head
    assert chs.startswith("| CHS | 0.75 | 8.00 | 4.00 | 2.00 | 250.00 | 0.00 | 3.50 | 252.00 | 4 |")
    assert "Contact Est." not in render_markdown(cells)  # Table I's layout by default
    tex = render_latex(cells, contact=True)
    assert r"\multicolumn{9}{c}" in tex and "Contact Est. (s)" in tex


def test_markdown_layout(sweep):
    md = render_markdown(summarize(load_trials([sweep])))
    lines = [line for line in md.splitlines() if line.startswith("|")]
    assert lines[0] == ("| Planner | Pipes: Succ. Rate | Num Iter. | Iter. (succ.) | Plan (s) | "
                        "Exec (s) | Pred (s) | Total (s) | n | Shelf: Succ. Rate | Num Iter. | "
                        "Iter. (succ.) | Plan (s) | Exec (s) | Pred (s) | Total (s) | n |")
    body = lines[2:]
    assert body == [
        ("| CHS | 0.75 | 8.00 | 4.00 | 2.00 | 250.00 | 0.00 | 252.00 | 4 "
         "| – | – | – | – | – | – | – | 0 |"),
        ("| CMAX + CNN | – | – | – | – | – | – | – | 0 | 0.50 | 13.00 | 6.00 | 6.00 | 200.00 | "
         "1.50 | 207.50 | 2 |"),
        ("| Ŵ (no pred) | 1.00 | 2.00 | 2.00 | 0.25 | 50.00 | 0.00 | 50.25 | 1 | – | – | – | – | – "
         "| – | – | 0 |"),
    ]
    assert "all n trials" in md and "failed trials are included" in md
    assert "divided equally among the scenes still active" in md
    assert md.endswith("\n\n*Note:* Plan (s) shows plan_s: the wall time of each batched plan "
                       "call divided among the scenes active in it. The per-trial latency (the "
                       "summed wall time of the plan calls a trial took part in) is "
                       "plan_wall_s.\n")


def test_markdown_plan_wall_s(sweep):
    cells = summarize(load_trials([sweep]), plan_column="plan_wall_s")
    md = render_markdown(cells, plan_column="plan_wall_s")
    body = [line for line in md.splitlines() if line.startswith("|")][2:]
    assert body[0] == ("| CHS | 0.75 | 8.00 | 4.00 | 4.00 | 250.00 | 0.00 | 252.00 | 4 "
                       "| – | – | – | – | – | – | – | 0 |")
    assert body[1].endswith("| 0.50 | 13.00 | 6.00 | 12.50 | 200.00 | 1.50 | 207.50 | 2 |")
    note = md.splitlines()[-1]
    assert note.startswith("*Note:* Plan (s) shows plan_wall_s: per trial, the summed wall time")


def test_paper_values_beside_ours(sweep):
    md = render_markdown(summarize(load_trials([sweep])), paper=True)
    body = [line for line in md.splitlines() if line.startswith("|")][2:]
    assert len(body) == 9  # every paper row, in the paper's order
    # Iter. (succ.) has no paper value: ours alone
    assert body[0].startswith("| CHS | 0.75 (0.83) | 8.00 (11.15) | 4.00 | 2.00 (0.48) | "
                              "250.00 (346.66) | 0.00 (0.00) | 252.00 (347.14) | 4 (200) | "
                              "– (0.52) | – (10.69) | – | – (12.55) |")
    assert body[1].startswith("| CHS + CNN | – (1.00) | – (5.76) | – | – (2.41) |")
    assert "parentheses are the paper's" in md

