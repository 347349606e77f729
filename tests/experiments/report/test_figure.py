"""Table I's figure (experiments.report.figure): every bar and paper mark inside the frame."""

import matplotlib
import matplotlib.pyplot as plt
import pytest

from experiments.report import figure as F
from experiments.report.load import Cell
from experiments.report.paper import PAPER

matplotlib.use("Agg")


def cell(exec_s, pred_s):
    return Cell(n=10, succ=0.5, iters=5.0, iters_success=4.0, plan=1.0, exec=exec_s,
                pred=pred_s, total=1.0 + exec_s + pred_s)


@pytest.mark.parametrize("paper", [False, True])
def test_the_tallest_bar_and_paper_mark_stay_below_the_top_of_the_frame(tmp_path, monkeypatch,
                                                                        paper):
    kept = []
    monkeypatch.setattr(plt, "close", kept.append)
    # The tallest stack has no prediction time: its zero-height Pred segment sits on its top,
    # which used to pin the axis there.
    cells = {("cmax", "none", "shelf"): cell(900.0, 0.0),
             ("chs", "cnn", "shelf"): cell(100.0, 2.0),
             ("chs", "none", "pipes"): cell(50.0, 0.0)}
    F.plot(cells, tmp_path / "t.png", paper=paper)
    (fig,) = kept
    marks = [PAPER[k[:2]][k[2]][5] for k in cells if paper and k[2] in PAPER.get(k[:2], {})]
    for ax in fig.axes:
        low, high = ax.get_ylim()
        assert low == 0 and high > 1.02 * max([901.0] + marks)
