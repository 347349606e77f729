"""Table I rendering on a synthetic trial table whose means are worked out by hand."""

import shutil

import pytest

from experiments import tables
from experiments.store import TrialStore

# Per-trial (success, num_iters, plan_s, exec_s, pred_s, total_s) of three variants.
TRIALS = {
    ("chs", "none", "pipes"): [
        (True, 3, 0.5, 100.0, 0.0, 100.5),
        (True, 5, 1.5, 200.0, 0.0, 201.5),
        (False, 20, 4.0, 400.0, 0.0, 404.0),
        (True, 4, 2.0, 300.0, 0.0, 302.0),
    ],
    ("cmax", "cnn", "shelf"): [
        (False, 20, 10.0, 300.0, 2.0, 312.0),
        (True, 6, 2.0, 100.0, 1.0, 103.0),
    ],
    ("wunknown", "none", "pipes"): [
        (True, 2, 0.25, 50.0, 0.0, 50.25),
    ],
}
# Means computed by hand from TRIALS (failures included in every column):
EXPECTED = {
    ("chs", "none", "pipes"):
        {"n": 4, "succ": 0.75, "iters": 8.0, "plan": 2.0, "exec": 250.0, "pred": 0.0,
         "total": 252.0},
    ("cmax", "cnn", "shelf"):
        {"n": 2, "succ": 0.5, "iters": 13.0, "plan": 6.0, "exec": 200.0, "pred": 1.5,
         "total": 207.5},
    ("wunknown", "none", "pipes"):
        {"n": 1, "succ": 1.0, "iters": 2.0, "plan": 0.25, "exec": 50.0, "pred": 0.0,
         "total": 50.25},
}


def rows_of(variant, backend="geometric", seed_offset=0):
    planner, predictor, domain = variant
    out = []
    for i, (succ, iters, plan, exe, pred, total) in enumerate(TRIALS[variant]):
        out.append({
            "success": succ, "num_iters": iters, "plan_s": plan, "exec_s": exe,
            "pred_s": pred, "total_s": total, "num_contacts": iters - 1, "path_length": 1.0,
            "expansions": 1000, "failure": "" if succ else "max_iters",
            "scene_seed": seed_offset + i, "scene_index": i, "domain": domain,
            "planner": planner, "predictor": predictor, "backend": backend,
            "batch_wall_s": 1.0, "n_devices": 1,
        })
    return out


@pytest.fixture
def sweep(tmp_path):
    """A sweep directory with one job directory per variant, nested like Hydra's."""
    root = tmp_path / "multirun" / "2026-12-13_10-00-00"
    for planner, predictor, domain in TRIALS:
        job = root / f"domain={domain},planner={planner},predictor={predictor}"
        store = TrialStore(job)
        rows = rows_of((planner, predictor, domain))
        store.append(rows[:1])  # two batches per job where possible
        if rows[1:]:
            store.append(rows[1:])
    return root


def test_summarize_matches_hand_computed_means(sweep):
    table = tables.load_trials([sweep])
    assert table.num_rows == 7
    cells = tables.summarize(table)
    assert set(cells) == set(EXPECTED)
    for key, want in EXPECTED.items():
        got = cells[key]
        assert got.n == want["n"]
        for metric in ("succ", "iters", "plan", "exec", "pred", "total"):
            assert getattr(got, metric) == pytest.approx(want[metric]), (key, metric)


def test_labels_follow_the_paper():
    assert [tables.label(*r) for r in tables.ROWS] == [
        "CHS", "CHS + CNN", "CHS + Diffusion", "CMAX", "CMAX + CNN", "CMAX + Diffusion",
        "Ŵ (no pred)", "Ŵ + CNN", "Ŵ + Diffusion"]


def test_markdown_layout(sweep):
    md = tables.render_markdown(tables.summarize(tables.load_trials([sweep])))
    lines = [line for line in md.splitlines() if line.startswith("|")]
    assert lines[0] == ("| Planner | Pipes: Succ. Rate | Num Iter. | Plan (s) | Exec (s) | "
                        "Pred (s) | Total (s) | n | Shelf: Succ. Rate | Num Iter. | Plan (s) | "
                        "Exec (s) | Pred (s) | Total (s) | n |")
    body = lines[2:]
    assert body == [
        ("| CHS | 0.75 | 8.00 | 2.00 | 250.00 | 0.00 | 252.00 | 4 "
         "| – | – | – | – | – | – | 0 |"),
        ("| CMAX + CNN | – | – | – | – | – | – | 0 | 0.50 | 13.00 | 6.00 | 200.00 | 1.50 | "
         "207.50 | 2 |"),
        ("| Ŵ (no pred) | 1.00 | 2.00 | 0.25 | 50.00 | 0.00 | 50.25 | 1 | – | – | – | – | – | – "
         "| 0 |"),
    ]
    assert "all n trials" in md and "failed trials are included" in md
    assert "divided equally among the scenes still active" in md


def test_paper_values_beside_ours(sweep):
    md = tables.render_markdown(tables.summarize(tables.load_trials([sweep])), paper=True)
    body = [line for line in md.splitlines() if line.startswith("|")][2:]
    assert len(body) == 9  # every paper row, in the paper's order
    assert body[0].startswith("| CHS | 0.75 (0.83) | 8.00 (11.15) | 2.00 (0.48) | "
                              "250.00 (346.66) | 0.00 (0.00) | 252.00 (347.14) | 4 (200) | "
                              "– (0.52) |")
    assert body[1].startswith("| CHS + CNN | – (1.00) |")
    assert "parentheses are the paper's" in md


def test_latex_booktabs(sweep):
    tex = tables.render_latex(tables.summarize(tables.load_trials([sweep])))
    for piece in (r"\toprule", r"\cmidrule(lr){2-8}\cmidrule(lr){9-15}", r"\bottomrule",
                  r"\begin{tabular}{lrrrrrrr|rrrrrrr}",
                  r"\multicolumn{7}{c}{\textbf{Pipes (Valve Manipulation)}}"):
        assert piece in tex
    rows = [line for line in tex.splitlines() if line.endswith(r"\\") and "&" in line][2:]
    assert rows[0] == r"CHS & 0.75 & 8.00 & 2.00 & 250.00 & 0.00 & 252.00 & 4 & -- & -- & -- " \
                      r"& -- & -- & -- & 0 \\"
    assert rows[2].startswith(r"$\hat{W}_{\text{unknown}}$ (no pred) & 1.00")
    # a rule between planner families, as in the paper
    assert tex.count(r"\midrule") == 1 + 2


def test_cli_writes_markdown_latex_png(sweep, tmp_path, capsys):
    out = tmp_path / "results" / "tables" / "table1"
    assert tables.main([str(sweep), "--out", str(out), "--paper"]) == 0
    for suffix in (".md", ".tex"):
        assert (out.parent / ("table1" + suffix)).read_text(encoding="utf-8")
    png = (out.parent / "table1.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "| CHS | 0.75 (0.83)" in capsys.readouterr().out


def test_cli_default_output_is_beside_the_trials(sweep, monkeypatch, tmp_path):
    """Without --out the table goes into the (first) directory given, never into the shipped
    results/tables of the working directory."""
    monkeypatch.chdir(tmp_path)
    assert tables.main([str(sweep)]) == 0
    assert (sweep / "table1.md").read_text(encoding="utf-8").count("| CHS |") == 1
    assert not (tmp_path / "results").exists()


def test_several_directories_pool_and_duplicates_are_refused(sweep, tmp_path):
    extra = tmp_path / "extra"
    TrialStore(extra).append(rows_of(("chs", "none", "pipes"), seed_offset=100))
    cells = tables.summarize(tables.load_trials([sweep, extra]))
    assert cells[("chs", "none", "pipes")].n == 8
    assert cells[("chs", "none", "pipes")].succ == pytest.approx(0.75)

    again = tmp_path / "again"
    shutil.copytree(sweep / "domain=pipes,planner=chs,predictor=none", again)
    with pytest.raises(ValueError, match="is in both"):
        tables.load_trials([sweep, again])


def test_mixed_backends_need_a_choice(sweep, tmp_path):
    other = tmp_path / "mjx"
    TrialStore(other).append(rows_of(("chs", "none", "pipes"), backend="mjx"))
    table = tables.load_trials([sweep, other])
    with pytest.raises(ValueError, match="--backend"):
        tables.summarize(table)
    assert tables.summarize(table, backend="mjx")[("chs", "none", "pipes")].n == 4
    assert tables.summarize(table, backend="geometric")[("chs", "none", "pipes")].n == 4


def test_no_trials_is_an_error(tmp_path, capsys):
    assert tables.main([str(tmp_path), "--out", str(tmp_path / "t")]) == 1
    assert "no trials found" in capsys.readouterr().err
