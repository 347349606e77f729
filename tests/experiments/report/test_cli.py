"""The command line, `python -m experiments.tables`, on the synthetic trials."""

import pytest
from synthetic_trials import rows_of, write_old_table

from experiments import tables
from experiments.report import load_trials, render_markdown, summarize
from experiments.runner.store import TrialStore


def test_cli_writes_markdown_latex_png(sweep, tmp_path, capsys):
    out = tmp_path / "results" / "tables" / "table1"
    assert tables.main([str(sweep), "--out", str(out), "--paper"]) == 0
    for suffix in (".md", ".tex"):
        assert (out.parent / ("table1" + suffix)).read_text(encoding="utf-8")
    png = (out.parent / "table1.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "| CHS | 0.75 (0.83)" in capsys.readouterr().out

    assert tables.main([str(sweep), "--out", str(out), "--plan-column", "plan_wall_s"]) == 0
    md = (out.parent / "table1.md").read_text(encoding="utf-8")
    assert "| CHS | 0.75 | 8.00 | 4.00 | 4.00 | 250.00 |" in md
    assert "Plan (s) shows plan_wall_s" in md
    tex = (out.parent / "table1.tex").read_text(encoding="utf-8")
    assert r"Plan (s) shows plan\_wall\_s" in tex
    capsys.readouterr()
    with pytest.raises(SystemExit):
        tables.main([str(sweep), "--plan-column", "exec_s"])
    assert "invalid choice" in capsys.readouterr().err


def test_tables_without_plan_wall_s(tmp_path, capsys):
    """Trial tables written before plan_wall_s: plan_s renders, plan_wall_s is refused."""
    old = tmp_path / "old"
    write_old_table(old / "pipes-chs", rows_of(("chs", "none", "pipes")))
    table = load_trials([old])
    assert table.column("plan_wall_s").null_count == 4
    cells = summarize(table)
    assert cells[("chs", "none", "pipes")].plan == pytest.approx(2.0)
    out = tmp_path / "t"
    assert tables.main([str(old), "--out", str(out), "--paper"]) == 0
    assert "| CHS | 0.75 (0.83) | 8.00 (11.15) | 4.00 | 2.00 (0.48) |" in capsys.readouterr().out
    assert tables.main([str(old), "--out", str(out), "--plan-column", "plan_wall_s"]) == 1
    assert "no trial has plan_wall_s" in capsys.readouterr().err

    # Pooled with newer tables, a cell of old trials has no plan_wall_s mean.
    new = tmp_path / "new"
    TrialStore(new).append(rows_of(("cmax", "cnn", "shelf")))
    cells = summarize(load_trials([old, new]), plan_column="plan_wall_s")
    assert cells[("cmax", "cnn", "shelf")].plan == pytest.approx(12.5)
    md = render_markdown(cells, plan_column="plan_wall_s")
    assert "| CHS | 0.75 | 8.00 | 4.00 | – | 250.00 |" in md


def test_cli_default_output_is_beside_the_trials(sweep, monkeypatch, tmp_path):
    """Without --out the table goes into the (first) directory given, never into the shipped
    results/tables of the working directory."""
    monkeypatch.chdir(tmp_path)
    assert tables.main([str(sweep)]) == 0
    assert (sweep / "table1.md").read_text(encoding="utf-8").count("| CHS |") == 1
    assert not (tmp_path / "results").exists()


def test_no_trials_is_an_error(tmp_path, capsys):
    assert tables.main([str(tmp_path), "--out", str(tmp_path / "t")]) == 1
    assert "no trials found" in capsys.readouterr().err

