"""Page furniture shared by every report page: size, titles, footers, panel grids."""

from __future__ import annotations

import math
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from qpguide.reporting.results import Results
from qpguide.reporting.style import PAGE

__all__ = ["page", "footer", "tolerances", "grid", "hide_unused"]


def page(title: str, subtitle: str = "") -> Figure:
    """An empty A4 landscape page with a bold title and an optional subtitle line."""
    fig = Figure(figsize=PAGE)
    FigureCanvasAgg(fig)  # one renderer (and text-size cache) measures all the page places
    fig.text(0.02, 0.975, title, fontsize=12, fontweight="bold", ha="left", va="top")
    if subtitle:
        fig.text(0.02, 0.945, subtitle, fontsize=9, ha="left", va="top", color="#333333")
    return fig


def footer(fig: Figure, res: Results, page_label: str) -> None:
    """Study name and page kind, bottom right."""
    fig.text(0.98, 0.012, f"qpguide report: {res.name} / {page_label}", ha="right",
             fontsize=6.5, color="#666666")


def tolerances(res: Results) -> tuple[float, float]:
    """Position [m] and heading [rad] tolerances of the study."""
    return res.tolerances


def grid(n: int) -> tuple[int, int]:
    """Rows and columns (at most 4) of a grid of ``n`` panels."""
    cols = min(4, max(1, math.ceil(math.sqrt(n * 1.4))))
    return math.ceil(n / cols), cols


def hide_unused(axes: Any, n: int, nr: int, nc: int) -> None:
    """Hide the empty cells of a grid; label the time axis of each column's lowest panel."""
    for j in range(n, nr * nc):
        axes[j // nc][j % nc].set_visible(False)
    for j in range(n):
        if j + nc >= n:
            ax = axes[j // nc][j % nc]
            ax.set_xlabel("t [s]")
            ax.xaxis.set_tick_params(labelbottom=True)
