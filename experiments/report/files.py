"""A table's files: `<out>.md`, `<out>.tex` and `<out>.png`."""

from __future__ import annotations

from pathlib import Path

from experiments.report.figure import plot
from experiments.report.latex import render_latex
from experiments.report.markdown import render_markdown


def write(cells, out: Path, paper: bool = False, plan_column: str = "plan_s",
          settings=None, contact: bool = False) -> tuple[Path, Path, Path]:
    """Write `<out>.md`, `<out>.tex` and `<out>.png` (parents created); returns the paths.
    `settings` (a `settings_note`) adds the settings note to the .md and .tex."""
    md_path, tex_path, png_path = (out.parent / (out.name + s) for s in (".md", ".tex", ".png"))
    out.parent.mkdir(parents=True, exist_ok=True)
    options = {"paper": paper, "plan_column": plan_column, "settings": settings,
               "contact": contact}
    md_path.write_text(render_markdown(cells, **options), encoding="utf-8")
    tex_path.write_text(render_latex(cells, **options), encoding="utf-8")
    plot(cells, png_path, paper=paper)
    return md_path, tex_path, png_path
