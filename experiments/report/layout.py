"""What a table of cells shows: its column groups (`table_domains`), its rows (`table_rows`)
and the text of one row's block of a domain (`domain_block`); shared by the renderers."""

from __future__ import annotations

import math

from experiments.report.paper import DOMAINS, PAPER, PAPER_METRICS, PAPER_N, ROWS, is_bound, metrics


def table_domains(cells) -> tuple[str, ...]:
    """The column groups: the paper's two domains, then any other domain in `cells` (a user's
    own, `domain=module:ATTR`)."""
    return DOMAINS + tuple(sorted({d for _, _, d in cells} - set(DOMAINS)))


def table_rows(cells, paper: bool) -> list[tuple[str, str]]:
    """Table I's rows: the paper's order, then other methods; bounds are never among them."""
    present = {(p, q) for p, q, _ in cells if not is_bound(q)}
    rows = [r for r in ROWS if paper or r in present]
    rows += sorted(present - set(ROWS))  # variants the paper does not have go last
    return rows


def _fmt(value: float | None) -> str:
    return "–" if value is None or math.isnan(value) else f"{value:.2f}"


def domain_block(cells, row, domain, paper: bool, contact: bool = False) -> list[str]:
    """The texts of `row`'s cells in the block of `domain`: its metrics (`metrics`), then n;
    `paper` puts the paper's values in parentheses beside them."""
    cell = cells.get((*row, domain))
    ref = PAPER.get(row, {}).get(domain) if paper else None
    ref = dict(zip(PAPER_METRICS, ref)) if ref is not None else {}
    out = []
    for m in metrics(contact)[0]:
        s = _fmt(getattr(cell, m) if cell else None)
        if m in ref:
            s += f" ({_fmt(float(ref[m]))})"
        out.append(s)
    n = str(cell.n) if cell else "0"
    if ref:
        n += f" ({PAPER_N})"
    return out + [n]
