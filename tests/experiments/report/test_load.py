"""Loading trials and their means per (planner, predictor, domain)."""

import shutil

import pytest
from synthetic_trials import EXPECTED, rows_of

from experiments.report import load_trials, render_markdown, summarize
from experiments.runner.store import TrialStore


def test_summarize_matches_hand_computed_means(sweep):
    table = load_trials([sweep])
    assert table.num_rows == 7
    cells = summarize(table)
    assert set(cells) == set(EXPECTED)
    for key, want in EXPECTED.items():
        got = cells[key]
        assert got.n == want["n"]
        for metric in ("succ", "iters", "iters_success", "plan", "exec", "pred", "total"):
            assert getattr(got, metric) == pytest.approx(want[metric]), (key, metric)


def test_summarize_plan_wall_s(sweep):
    cells = summarize(load_trials([sweep]), plan_column="plan_wall_s")
    for key, want in EXPECTED.items():
        assert cells[key].plan == pytest.approx(want["plan_wall"]), key
        assert cells[key].total == pytest.approx(want["total"]), key  # total_s unchanged
    with pytest.raises(ValueError, match="plan_column"):
        summarize(load_trials([sweep]), plan_column="exec_s")


def test_several_directories_pool_and_duplicates_are_refused(sweep, tmp_path):
    extra = tmp_path / "extra"
    TrialStore(extra).append(rows_of(("chs", "none", "pipes"), seed_offset=100))
    cells = summarize(load_trials([sweep, extra]))
    assert cells[("chs", "none", "pipes")].n == 8
    assert cells[("chs", "none", "pipes")].succ == pytest.approx(0.75)

    again = tmp_path / "again"
    shutil.copytree(sweep / "domain=pipes,planner=chs,predictor=none", again)
    with pytest.raises(ValueError, match="is in both"):
        load_trials([sweep, again])


def test_mixed_backends_need_a_choice(sweep, tmp_path):
    other = tmp_path / "mjx"
    TrialStore(other).append(rows_of(("chs", "none", "pipes"), backend="mjx"))
    table = load_trials([sweep, other])
    with pytest.raises(ValueError, match="--backend"):
        summarize(table)
    assert summarize(table, backend="mjx")[("chs", "none", "pipes")].n == 4
    assert summarize(table, backend="geometric")[("chs", "none", "pipes")].n == 4


def test_iters_success_of_a_cell_without_success(tmp_path):
    """A cell whose trials all failed has no success-only mean: None, shown as '–'."""
    failed = {("cmax", "none", "pipes"): [
        ("max_iters", 20, 1.0, 1.0, 10.0, 0.0, 11.0),
        ("plan_capacity", 7, 3.0, 3.0, 30.0, 0.0, 33.0),
    ]}
    TrialStore(tmp_path / "job").append(rows_of(("cmax", "none", "pipes"), trials=failed))
    cell = summarize(load_trials([tmp_path]))[("cmax", "none", "pipes")]
    assert (cell.n, cell.succ, cell.iters, cell.iters_success) == (2, 0.0, 13.5, None)
    body = [line for line in render_markdown({("cmax", "none", "pipes"): cell}).splitlines()
            if line.startswith("| CMAX")]
    assert body == ["| CMAX | 0.00 | 13.50 | – | 2.00 | 20.00 | 0.00 | 22.00 | 2 "
                    "| – | – | – | – | – | – | – | 0 |"]


def test_expansions_per_plan_pool_the_trials(sweep):
    cells = summarize(load_trials([sweep]))
    # every trial expanded 1000 nodes: CHS's 4 trials 4000 over 3 + 5 + 20 + 4 = 32 plans
    assert cells[("chs", "none", "pipes")].exp_per_plan == pytest.approx(4000 / 32)

