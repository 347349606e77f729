"""The paper's rows and labels."""

from experiments.report import ROWS, label


def test_labels_follow_the_paper():
    assert [label(*r) for r in ROWS] == [
        "CHS", "CHS + CNN", "CHS + Diffusion", "CMAX", "CMAX + CNN", "CMAX + Diffusion",
        "Ŵ (no pred)", "Ŵ + CNN", "Ŵ + Diffusion"]

