"""Table I's times as a figure: stacked bars per row, one panel per domain."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.report.layout import table_domains, table_rows
from experiments.report.paper import PAPER, domain_title, label


def plot(cells, path: str | Path, paper: bool = False) -> None:
    """Stacked bars of plan/exec/pred seconds per variant, one panel per domain (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, domains = table_rows(cells, paper=False), table_domains(cells)
    width = len(domains) * (1.5 + 0.7 * len(rows))
    fig, axes = plt.subplots(1, len(domains), figsize=(width, 4.5), sharey=True, squeeze=False)
    stages = (("plan", "Plan", "tab:blue"), ("exec", "Exec", "tab:orange"),
              ("pred", "Pred", "tab:green"))
    x = np.arange(len(rows))
    top = 0.0
    for ax, domain in zip(axes[0], domains):
        bottom = np.zeros(len(rows))
        for metric, name, color in stages:
            h = np.array([getattr(cells[(*r, domain)], metric) if (*r, domain) in cells
                          else 0.0 for r in rows])
            ax.bar(x, h, bottom=bottom, color=color, label=name, width=0.7)
            bottom += h
        top = max(top, bottom.max())
        for i, r in enumerate(rows):
            if (*r, domain) not in cells:
                ax.text(i, 0, "no trials", ha="center", va="bottom", rotation=90, fontsize=8)
        if paper:
            ref = [PAPER.get(r, {}).get(domain) for r in rows]
            xs = [i for i, v in enumerate(ref) if v is not None]
            totals = [ref[i][5] for i in xs]
            ax.scatter(xs, totals, marker="_", s=400, color="black", label="Paper total",
                       zorder=3)
            top = max([top] + totals)
        ax.set_title(domain_title(domain))
        ax.set_xticks(x, [label(*r) for r in rows], rotation=30, ha="right")
        ax.grid(axis="y", alpha=0.3)
    # A stacked bar's zero-height top segment pins autoscaling at the tallest total: set the
    # headroom by hand so that bar does not touch the frame.
    axes[0][0].set_ylim(0, 1.06 * top if top > 0 else 1.0)
    axes[0][0].set_ylabel("Mean time per trial (s)")
    handles, labels = axes[0][-1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.94))  # the legend sits above the panels, clear of bars
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
