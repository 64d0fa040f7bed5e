"""Page size, fonts and the colour of every compared law, fixed for reproducible PDFs."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = ["PAGE", "RC", "VariantStyle", "variant_styles", "variant_name"]

PAGE = (11.69, 8.27)
"""A4 landscape [in]."""

RC: dict[str, Any] = {
    "font.size": 8.0,
    "axes.titlesize": 9.0,
    "axes.labelsize": 8.0,
    "legend.fontsize": 7.5,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
    "pdf.fonttype": 42,
    "svg.hashsalt": "qpguide",
    "path.simplify": True,
    "axes.titley": 1.0,
    "axes.titlepad": 4.0,
}
"""rcParams of every page (TrueType fonts; fixed hash salt for reproducible output; a
fixed title position, which spares matplotlib measuring every tick label to place it)."""

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#17becf", "#bcbd22", "#7f7f7f")
_LINESTYLES = {"position": "-", "heading": "--", "none": "-."}


class VariantStyle(dict[str, Any]):
    """Keyword arguments of ``plot`` for one ``(label, priority)``."""


def variant_name(label: str, priority: str) -> str:
    """``"sigma (position)"``; a law without priorities is named alone."""
    return label if priority == "none" else f"{label} ({priority})"


def variant_styles(variants: Iterable[tuple[str, str]]) -> dict[tuple[str, str], VariantStyle]:
    """Colour by label (in order of first appearance), line style by priority."""
    colors: dict[str, str] = {}
    out: dict[tuple[str, str], VariantStyle] = {}
    for label, prio in variants:
        if label not in colors:
            colors[label] = _COLORS[len(colors) % len(_COLORS)]
        out[(label, prio)] = VariantStyle(color=colors[label],
                                          linestyle=_LINESTYLES.get(prio, "-"),
                                          label=variant_name(label, prio))
    return out
