"""Pages of the plant-option sweeps (:mod:`qpguide.reporting.sweeps`).

Each sweep gets the position error's growth after the start and both settling
times against the swept option, one line per law and priority; a run in
which an error never settled is drawn as an open marker.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from qpguide.reporting.layout import footer, page
from qpguide.reporting.results import Results
from qpguide.reporting.style import VariantStyle, variant_styles
from qpguide.reporting.sweeps import (
    GROWTH_SEEN,
    OPTION_UNITS,
    Sweep,
    SweepLine,
    plant_sweeps,
    sweep_lines,
)
from qpguide.reporting.tables import variant

__all__ = ["draw_growth", "sweep_pages"]


def _xlabel(sweep: Sweep) -> str:
    unit = OPTION_UNITS.get(sweep.option)
    return f"{sweep.option} [{unit}]" if unit else sweep.option


def _draw(ax: Axes, sweep: Sweep, lines: Sequence[SweepLine],
          styles: dict[tuple[str, str], VariantStyle], values: str, scale: float,
          legend: bool) -> None:
    for ln in lines:
        st = styles[ln.variant]
        x = np.array(ln.x)
        y = np.array(getattr(ln, values), dtype=float) * scale
        ok = np.array(ln.settled())
        ax.plot(x, y, color=st["color"], linestyle=st["linestyle"], linewidth=1.0, label=ln.name)
        ax.plot(x[ok], y[ok], "o", color=st["color"], markersize=3.5)
        ax.plot(x[~ok], y[~ok], "o", markerfacecolor="none", markeredgecolor=st["color"],
                markersize=4.5)
    ax.set_xlabel(_xlabel(sweep), fontsize=7)
    if min(sweep.values) > 0 and max(sweep.values) >= 20 * min(sweep.values):
        ax.set_xscale("log")  # e.g. servo bandwidths from 0.5 to 30 rad/s
    ax.tick_params(labelsize=6.5)
    if legend and lines:
        ax.legend(fontsize=6, loc="best")


def draw_growth(ax: Axes, sweep: Sweep, lines: Sequence[SweepLine],
                styles: dict[tuple[str, str], VariantStyle], legend: bool = True) -> None:
    """The position error's growth after the start [mm] against the swept option."""
    _draw(ax, sweep, lines, styles, "growth_e_r", 1e3, legend)
    ax.axhline(GROWTH_SEEN * 1e3, color="0.5", linewidth=0.6, linestyle=":")
    ax.set_ylabel(r"growth of $e_r$ [mm]", fontsize=7)
    ax.set_title(f"{sweep.option} ({sweep.fixed}); open marker: an error never settled",
                 fontsize=7)


def sweep_pages(res: Results) -> Iterator[Figure]:
    """One page per sweep: growth of ``e_r``, and both settling times, against the option."""
    rows = res.rows
    styles = variant_styles(variant(r) for r in rows)
    for sweep in plant_sweeps(res.study):
        lines = sweep_lines(sweep, rows)
        if not lines:
            continue
        fig = page(f"Sweep of {sweep.option}: {sweep.fixed}")
        axes = [fig.add_axes((0.06 + 0.32 * k, 0.14, 0.26, 0.68)) for k in range(3)]
        draw_growth(axes[0], sweep, lines, styles)
        for ax, values, name in ((axes[1], "settle_position", r"$e_r$"),
                                 (axes[2], "settle_heading", r"$e_\phi$")):
            _draw(ax, sweep, lines, styles, values, 1.0, legend=False)
            ax.set_ylabel(f"settling time of {name} [s]", fontsize=7)
            finite = [v for ln in lines for v in getattr(ln, values) if math.isfinite(v)]
            if finite:
                ax.set_ylim(0.0, max(finite) * 1.15 + 0.1)
        fig.text(0.06, 0.06, "Settling times of runs that never settled are not drawn "
                 f"(open markers on the left panel). Dotted: a growth of {GROWTH_SEEN * 100:g} "
                 "cm.", fontsize=6.5)
        footer(fig, res, "sweeps")
        yield fig
