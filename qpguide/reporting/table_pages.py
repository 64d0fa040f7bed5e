"""Comparison tables packed onto pages, and the findings pages."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Collection, Iterator, Sequence

from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from qpguide.reporting import tables as tb
from qpguide.reporting.findings import findings
from qpguide.reporting.layout import footer, page, tolerances
from qpguide.reporting.results import Results
from qpguide.reporting.style import style_table_cells
from qpguide.roles import PAPER_LAW

__all__ = ["tables_pages", "findings_pages", "draw_table"]


def _col_widths(table: tb.Table) -> list[float]:
    lens = [max(len(str(c)) for c in col) for col in zip(table.header, *table.rows,
                                                          strict=True)]
    lens = [max(4, min(n, 40)) for n in lens]
    total = float(sum(lens))
    return [n / total for n in lens]


ROW_H = 0.026
"""Height of one table row [figure fraction]."""
TOP, BOTTOM = 0.91, 0.05


def _table_height(n_rows: int, note_lines: int) -> float:
    return 0.03 + (n_rows + 1.8) * ROW_H + 0.016 * note_lines + 0.025


def draw_table(fig: Figure, title: str, table: tb.Table, chunk: list[list[str]], y: float,
               widths: Sequence[float], header_chars: int, fontsize: float,
               highlight: Collection[int] = (), more: str = "", note_chars: int = 200
               ) -> float:
    """Draw ``chunk`` of ``table`` under ``title`` with its top at ``y``, then the line
    ``more`` (if any) and the note; returns the next free ``y``."""
    fig.text(0.03, y, title, fontsize=9.5, fontweight="bold", va="top")
    y -= 0.03
    h = (len(chunk) + 1.8) * ROW_H
    ax = fig.add_axes((0.03, y - h, 0.94, h))
    ax.axis("off")
    header = [textwrap.fill(c, header_chars) for c in table.header]
    tab = ax.table(cellText=chunk, colLabels=header, colWidths=widths, cellLoc="right",
                   bbox=Bbox.from_bounds(0.0, 0.0, 1.0, 1.0))
    tab.auto_set_font_size(False)
    tab.set_fontsize(fontsize)
    style_table_cells(tab, len(chunk), table.align_left, highlight)
    y -= h + 0.008
    if more:
        fig.text(0.03, y, more, fontsize=6.5, va="top")
        y -= 0.02
    if table.note:
        lines = textwrap.wrap(table.note, note_chars)
        fig.text(0.03, y, "\n".join(lines), fontsize=6.5, color="#333333", va="top")
        y -= 0.016 * len(lines)
    return y - 0.025


def tables_pages(res: Results, tables: Sequence[tb.Table]) -> Iterator[Figure]:
    """The tables packed onto as few pages as they need, long ones split across pages."""
    fig: Figure | None = None
    y = TOP
    full = int((TOP - BOTTOM - _table_height(0, 3)) / ROW_H)
    for table in tables:
        note_lines = len(textwrap.wrap(table.note, 200)) + 1 if table.note else 0
        chunks = [table.rows[k:k + full] for k in range(0, max(1, len(table.rows)), full)]
        for c, chunk in enumerate(chunks):
            need = _table_height(len(chunk), note_lines)
            if fig is None or y - need < BOTTOM:
                if fig is not None:
                    footer(fig, res, "tables")
                    yield fig
                fig = page("Comparison tables")
                y = TOP - 0.02
            title = table.title + (f" (part {c + 1} of {len(chunks)})" if len(chunks) > 1
                                   else "")
            shaded = {i for i in range(1, len(chunk) + 1) if c * full + i - 1 in table.highlight}
            y = draw_table(fig, title, table, chunk, y, _col_widths(table), 14,
                           6.8 if len(table.header) > 10 else 7.5, shaded)
    if fig is not None:
        footer(fig, res, "tables")
        yield fig


def gap_pages(res: Results) -> Iterator[Figure]:
    """One step per sigma run where eq. (34) books capacity no wheel uses (the runner's
    ``record["gap"]``), two runs to a page."""
    items = []
    for r in res.rows:
        if r.get("controller") != PAPER_LAW or r.get("status") != "ok":
            continue
        gap = res.record(str(r["run_id"])).get("gap")
        if gap and "text" in gap:
            items.append((r, gap))
    for i in range(0, len(items), 2):
        fig = page("Why the paper's law is conservative: one step, wheel by wheel",
                   "eq. (34) subtracts infinity norms that can sit on different wheels or "
                   "cancel on the same wheel; 'exact' re-does the bookkeeping per wheel")
        y = 0.9
        for r, gap in items[i:i + 2]:
            fig.text(0.03, y, f"run {r['run_id']}: the step where exact uses the most more of "
                     "the bound than sigma", fontsize=8.5, fontweight="bold", va="top")
            body = []
            for line in str(gap["text"]).splitlines():
                body += textwrap.wrap(line, 160) or [""]
            fig.text(0.03, y - 0.03, "\n".join(body), fontsize=6.6, family="monospace",
                     va="top")
            y -= 0.44
        footer(fig, res, "conservatism of eq. (34)")
        yield fig


def findings_pages(res: Results) -> Iterator[Figure]:
    ptol, htol = tolerances(res)
    sections = findings(res.rows, res.feasibility, ptol, htol)
    lines: list[tuple[str, str]] = []
    for heading, sentences in sections:
        lines.append(("h", heading))
        for s in sentences:
            wrapped = textwrap.wrap(s, 150)
            lines.append(("b", "- " + wrapped[0]))
            lines += [("c", "  " + w) for w in wrapped[1:]]
        lines.append(("gap", ""))
    per_page = 42
    n_pages = max(1, math.ceil(len(lines) / per_page))
    for p in range(n_pages):
        fig = page("Findings (generated from the metrics table)"
                    + (f" ({p + 1}/{n_pages})" if n_pages > 1 else ""))
        y = 0.91
        for kind, text in lines[p * per_page:(p + 1) * per_page]:
            if kind == "h":
                fig.text(0.04, y, text, fontsize=10, fontweight="bold", va="top")
                y -= 0.028
            elif kind == "gap":
                y -= 0.01
            else:
                fig.text(0.05, y, text, fontsize=8, va="top")
                y -= 0.02
        footer(fig, res, "findings")
        yield fig
