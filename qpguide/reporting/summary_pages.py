"""The front pages of a report: the summary (page 1) and the table of contents."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from qpguide.reporting.findings import Headline, experiment_sentences, headline, summary_findings
from qpguide.reporting.layout import footer, page
from qpguide.reporting.results import Results
from qpguide.reporting.style import PAGE, variant_styles
from qpguide.reporting.sweep_pages import draw_growth
from qpguide.reporting.sweeps import plant_sweeps, sweep_findings, sweep_lines
from qpguide.reporting.tables import variant

__all__ = ["summary_pages", "contents_pages", "contents_page_count", "contents_fit",
           "CONTENTS_LINES", "TocEntry"]

TocEntry = tuple[str, int]
"""``(title, page index counted from 0 in the whole report)``."""

POSITION_COLOR, HEADING_COLOR = "#1f77b4", "#ff7f0e"


def _draw_headline(ax: Axes, h: Headline, duration: float) -> None:
    """Horizontal bars: settling time of each task per law and priority, bound use beside."""
    lines = h.lines
    y = np.arange(len(lines))[::-1].astype(float)
    width = 0.38
    for offset, attr, color, name in ((width / 2, "settle_position", POSITION_COLOR,
                                       r"position $e_r$"),
                                      (-width / 2, "settle_heading", HEADING_COLOR,
                                       r"heading $e_\phi$")):
        vals = np.array([getattr(ln, attr) for ln in lines], dtype=float)
        never = ~np.isfinite(vals)
        ax.barh(y + offset, np.where(never, duration, vals), height=width, color=color,
                label=name, hatch=None)
        if never.any():
            ax.barh((y + offset)[never], np.full(int(never.sum()), duration), height=width,
                    color="none", edgecolor="k", hatch="///", linewidth=0.5)
        for yi, ln, v in zip(y, lines, vals, strict=True):
            high = ln.priority != "none" and attr == f"settle_{ln.priority}"
            if high:  # the high-priority task: outlined
                ax.barh(yi + offset, v if math.isfinite(v) else duration, height=width,
                        color="none", edgecolor="k", linewidth=1.0)
    ax.set_yticks(y, [ln.name for ln in lines], fontsize=7)  # the longest names fit
    ax.set_xlabel(r"settling time $t_s$ [s]" + (" (median over the runs)" if h.random else ""))
    finite = [v for ln in lines for v in (ln.settle_position, ln.settle_heading)
              if math.isfinite(v)]
    right = max([*finite, 1.0]) * 1.35
    ax.set_xlim(0.0, right)
    for yi, ln in zip(y, lines, strict=True):
        use = "-" if not math.isfinite(ln.bound_use) else f"{ln.bound_use:.2f}"
        ax.text(right * 0.985, yi, use, ha="right", va="center", fontsize=7,
                family="monospace")
    ax.text(right * 0.985, y[0] + 0.55, "bound\nused", ha="right", va="bottom", fontsize=6.5,
            color="#333333")
    ax.set_ylim(-0.7, len(lines) + 0.9)
    ax.grid(axis="y", visible=False)
    ax.legend(loc="lower right", bbox_to_anchor=(0.86, 0.0), fontsize=7, frameon=True)
    ax.set_title("Settling time of each task\n(outlined: high-priority task; hatched: never "
                 "settled)", fontsize=8)


def _findings_lines(res: Results) -> list[tuple[str, str]]:
    sections = [("Sweeps of plant options", sweep_findings(res.study, res.rows)),
                *summary_findings(res.rows, *res.tolerances)]
    out: list[tuple[str, str]] = []
    for heading, sentences in sections:
        if sentences:
            out += [("h", heading), *(("b", s) for s in sentences)]
    return out


def _flow(fig: Figure, items: list[tuple[str, str]], x: float, y: float, width: int,
          bottom: float = 0.05) -> tuple[list[tuple[str, str]], float]:
    """Draw headings and bullets from ``y`` down; returns the items that did not fit (a
    continued section starts with its heading again) and the first free ``y``."""
    heading = ""
    for k, (kind, text) in enumerate(items):
        if kind == "h":
            if y - 0.06 < bottom:
                return items[k:], y
            heading = text
            fig.text(x, y, text, fontsize=8.5, fontweight="bold", va="top")
            y -= 0.026
            continue
        wrapped = textwrap.wrap(text, width)
        if y - 0.0175 * len(wrapped) < bottom:
            return [("h", f"{heading} (continued)"), *items[k:]], y
        fig.text(x + 0.005, y, "- " + "\n  ".join(wrapped), fontsize=7, va="top")
        y -= 0.0175 * len(wrapped) + 0.008
    return [], y


def summary_pages(res: Results) -> tuple[list[Figure], float]:
    """Pages 1-2 (the experiment, the headline figure, findings in numbers) and the free
    height at the bottom of page 2 for :func:`contents_pages` (0: no page 2)."""
    rows = res.rows
    ptol, htol = res.tolerances
    fig = Figure(figsize=PAGE)
    fig.text(0.03, 0.965, f"Study '{res.name}': summary", fontsize=16, fontweight="bold",
             va="top")
    text = textwrap.wrap(" ".join(experiment_sentences(rows, res.study, (ptol, htol))), 185)
    fig.text(0.03, 0.915, "\n".join(text), fontsize=8, va="top")
    y = 0.915 - 0.021 * len(text) - 0.02
    sweeps = [(s, ls) for s in plant_sweeps(res.study) if (ls := sweep_lines(s, rows))]
    h = None if sweeps else headline(rows)
    if sweeps:
        styles = variant_styles(variant(r) for r in rows)
        fig.text(0.03, y, "Growth of the position error after the start, by swept option",
                 fontsize=8.5, fontweight="bold", va="top")
        top, bottom = y - 0.07, 0.08
        height = (top - bottom) / len(sweeps)
        for k, (sweep, lines) in enumerate(sweeps):
            ax = fig.add_axes((0.08, top - (k + 1) * height + 0.055, 0.34, height - 0.085))
            draw_growth(ax, sweep, lines, styles, legend=False)
        names = {ln.name: ln.variant for _, ls in sweeps for ln in ls}
        fig.legend([Line2D([], [], **{**styles[v], "label": n}) for n, v in names.items()],
                   list(names), loc="upper left", bbox_to_anchor=(0.03, y - 0.02),
                   ncol=4, fontsize=6.5, frameon=False)
    elif h is not None:
        fig.text(0.03, y, "\n".join(textwrap.wrap(h.title, 75)), fontsize=8.5,
                 fontweight="bold", va="top")
        ax = fig.add_axes((0.13, 0.12, 0.30, y - 0.2))
        _draw_headline(ax, h, float(res.study.get("duration", 30.0)))
        fig.text(0.03, 0.03, r"bound used: mean of $\max_j |\dot q_j| / \dot q_{\max,j}$ over "
                 "the steps where the law limited the command, or, for a law that never limits "
                 "it (unsaturated), where the command exceeded the wheel bound\n('-': no such "
                 "step; > 1: the law exceeded the wheel bound)", fontsize=6.5, color="#333333",
                 va="bottom")
    fig.text(0.47, y, "Findings in numbers (from the metrics table)", fontsize=10,
             fontweight="bold", va="top")
    rest, _ = _flow(fig, _findings_lines(res), 0.47, y - 0.035, 108, bottom=0.07)
    footer(fig, res, "summary")
    figs = [fig]
    free = 0.0
    if rest:
        fig2 = page("Summary (continued): findings in numbers")
        left, free = _flow(fig2, rest, 0.03, 0.92, 200)
        if left:
            fig2.text(0.03, 0.04, "... more in the Findings section", fontsize=7,
                      style="italic")
            free = 0.0
        footer(fig2, res, "summary")
        figs.append(fig2)
    return figs, free


CONTENTS_LINES = 44
"""Entries per column of a full contents page (two columns per page)."""
LINE_H = 0.019


def _contents_lines(height: float) -> int:
    return max(0, int((height - 0.07) / LINE_H))


def contents_fit(n_entries: int, free: float) -> bool:
    """Whether ``n_entries`` contents lines fit in two columns of height ``free``."""
    return 2 * _contents_lines(free) >= n_entries


def _draw_contents(fig: Figure, entries: Sequence[TocEntry], top: float, per_col: int) -> None:
    fig.text(0.03, top, "Contents", fontsize=10, fontweight="bold", va="top")
    fig.text(0.12, top - 0.002, "(page numbers of the PDF; its outline holds the same entries)",
             fontsize=7, color="#555555", va="top")
    for c in range(2):
        col = entries[c * per_col:(c + 1) * per_col]
        x = 0.04 + 0.48 * c
        for i, (title, index) in enumerate(col):
            yy = top - 0.035 - i * LINE_H
            fig.text(x, yy, textwrap.shorten(title, 88, placeholder="..."), fontsize=7.5,
                     va="top")
            fig.text(x + 0.44, yy, str(index + 1), fontsize=7.5, va="top", ha="right")


def contents_pages(res: Results, entries: Sequence[TocEntry], on: Figure | None = None,
                   free: float = 0.0) -> list[Figure]:
    """The table of contents (1-based page numbers): under the summary's page ``on`` if it
    fits in its free height ``free`` (:func:`contents_fit`), else on pages of its own."""
    if on is not None and contents_fit(len(entries), free):
        _draw_contents(on, entries, free - 0.01, _contents_lines(free))
        return []
    per_page = 2 * CONTENTS_LINES
    figs = []
    for p in range(contents_page_count(len(entries))):
        fig = page("")
        _draw_contents(fig, entries[p * per_page:(p + 1) * per_page], 0.96, CONTENTS_LINES)
        footer(fig, res, "contents")
        figs.append(fig)
    return figs


def contents_page_count(n_entries: int) -> int:
    """Pages :func:`contents_pages` takes for ``n_entries`` entries on pages of their own."""
    return max(1, math.ceil(n_entries / (2 * CONTENTS_LINES)))
