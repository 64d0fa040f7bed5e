"""Page size, fonts and the colour of every compared law, fixed for reproducible PDFs."""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Iterable
from typing import Any

from matplotlib.axis import Axis
from matplotlib.ticker import Formatter, LogLocator, NullFormatter, NullLocator

__all__ = ["style_table_cells", "PAGE", "RC", "VariantStyle", "variant_styles",
           "variant_name",
           "family_of", "math_symbol", "QDOT", "QDOT_MAX", "E_R", "E_PHI", "ABS_E_PHI",
           "log_axis", "power_label", "PEAK_RATIO", "DENSE_POINTS", "raster"]

QDOT = r"$\dot q_j$"
"""Speed of wheel ``j`` (wheels numbered 1..N in every figure)."""
QDOT_MAX = r"$\dot q_{\max}$"
E_R = r"$e_r$"
E_PHI = r"$e_\phi$"
ABS_E_PHI = r"$|e_\phi|$"
PEAK_RATIO = "max wheel speed / limit"
"""``max_j |qdot_j| / qdot_max`` in words: the title of every wheel panel holds it and its
value, and in words it is text, not mathtext laid out anew for each panel."""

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
    "savefig.dpi": 120,
}
"""rcParams of every page (TrueType fonts; fixed hash salt for reproducible output; a
fixed title position, which spares matplotlib measuring every tick label to place it;
120 dpi for the dense series drawn as images, :func:`raster`)."""

DENSE_POINTS = 400
"""Points above which a series is drawn as an image in the PDF (:func:`raster`)."""

RASTER_BELOW = 0.45
"""Rasterisation z-order of an axes with dense series: under its grid, ticks and spines
(z-order 0.5 and above), which stay vector."""


def raster(ax: Any, n_points: int, layer: int = 0) -> dict[str, Any]:
    """``plot`` keywords of a series of ``n_points`` in ``ax``: drawn as an image if dense.

    A time series of 2000 samples drawn as a vector path costs the PDF tens of
    kilobytes and the viewer its drawing time, and shows nothing more at the
    page's resolution than an image of it. The dense series of an axes are put
    below :data:`RASTER_BELOW` (``layer`` 0-3 orders them: the grey context,
    the reference, the laws, their second lines) and drawn together into one
    image with the axes' background; text, ticks and the sparse lines (limits,
    tolerances, markers) stay vector above it. One image per axes, not one per
    line: each rasterised artist on its own costs a figure-sized buffer.
    """
    if n_points <= DENSE_POINTS:
        return {}
    ax.set_rasterization_zorder(RASTER_BELOW)
    return {"zorder": 0.05 + 0.1 * min(max(layer, 0), 3), "antialiased": False}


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


def family_of(controller: str, priority: str) -> str:
    """The panel a law is drawn in when laws are compared in small multiples.

    Laws without task priorities (unsaturated, clip, scale) share one panel;
    every task-priority controller (sigma, exact, lexqp, mpc, ...) has its own,
    holding its labels (``mpc_weighted``, ``mpc_lex``) under both priorities.
    """
    return "no task priority" if priority == "none" else controller


_GREEK = {"phi", "theta", "omega", "gamma", "rho", "sigma", "psi", "alpha", "beta", "xi"}


def _token(tok: str) -> str:
    """One ASCII symbol (``rdot_d``, ``Kphi``, ``e_phi``, ``qdot_max``) as mathtext."""
    m = re.fullmatch(r"([A-Za-z]+?)(dot)?(?:_([A-Za-z0-9]+))?", tok)
    if m is None:
        return r"\mathrm{" + tok.replace("_", r"\_") + "}"
    base, dot, sub = m.groups()
    if base[0].isupper() and len(base) > 1 and sub is None:  # gains: Kr, Kphi
        base, sub = base[0], base[1:]

    def sym(x: str) -> str:
        return "\\" + x if x in _GREEK else x

    if len(base) > 1 and base not in _GREEK:
        return r"\mathrm{" + tok.replace("_", r"\_") + "}"
    out = (r"\dot{" + sym(base) + "}") if dot else sym(base)
    if sub:
        sub_txt = r"\max" if sub == "max" else sym(sub)
        out += "_{" + sub_txt + "}"
    return out


def math_symbol(name: str) -> str:
    """An ASCII task or signal name as mathtext: ``"Kphi e_phi"`` -> ``$K_{\\phi} e_{\\phi}$``."""
    return "$" + r"\,".join(_token(t) for t in name.split()) + "$"


def style_table_cells(tab: Any, n_rows: int, align_left: int,
                      highlight: Collection[int] = ()) -> None:
    """The look of every table of the reports: thin lines, a bold shaded header row
    taller than the others, the first ``align_left`` columns left-aligned, and the
    body rows ``highlight`` (1 = the first) shaded red.

    Parameters
    ----------
    tab : matplotlib.table.Table
    n_rows : int
        Body rows drawn.
    align_left : int
    highlight : collection of int
    """
    n = n_rows + 1.8
    for (i, j), cell in tab.get_celld().items():
        cell.set_linewidth(0.3)
        cell.set_height((1.8 if i == 0 else 1.0) / n)
        if i == 0:
            cell.set_facecolor("#e8edf3")
            cell.set_text_props(fontweight="bold")
        if j < align_left:
            cell.set_text_props(ha="left")
        if i > 0 and i in highlight:
            cell.set_facecolor("#fde0dc")


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076"
                                            "\u2077\u2078\u2079")


def power_label(x: float) -> str:
    """A tick value of a log axis in plain Unicode: ``1e-3`` -> ``"10⁻³"``, ``2e-3`` ->
    ``"2·10⁻³"`` (the same text as matplotlib's mathtext labels, without mathtext)."""
    if not (math.isfinite(x) and x > 0):
        return ""
    k = math.floor(math.log10(x) + 1e-9)
    mantissa = x / 10.0**k
    power = "10" + str(k).translate(_SUPERSCRIPT)
    return power if abs(mantissa - 1.0) < 1e-6 else f"{mantissa:.3g}\u00b7{power}"


class _PowerLabels(Formatter):
    def __call__(self, x: float, pos: int | None = None) -> str:
        return power_label(x)


class _DecadeLocator(LogLocator):
    """Ticks at the decades; at 1, 2 and 5 times them on an axis of under two decades,
    which would otherwise show one labelled tick or none."""

    def tick_values(self, vmin: float, vmax: float) -> Any:
        lo, hi = min(vmin, vmax), max(vmin, vmax)
        self.set_params(subs=(1.0, 2.0, 5.0) if 0 < lo and hi < 100 * lo else (1.0,))
        return super().tick_values(vmin, vmax)


def log_axis(axis: Axis) -> None:
    """Label a log-scale axis at its decades in plain Unicode (``10⁻³``), without minor ticks.

    Minor ticks (eight per decade, each a tick line and an empty label) and the
    mathtext of matplotlib's default labels cost most of a page's drawing time
    and say nothing the grid lines at the decades do not. Call it after the
    last ``semilogy``/``loglog`` of the axes: setting a log scale resets the
    tickers (of every axes sharing this axis).
    """
    axis.set_major_locator(_DecadeLocator(base=10.0))
    axis.set_major_formatter(_PowerLabels())
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())

