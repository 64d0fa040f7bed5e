"""Finding text a reader cannot read on a drawn figure: overlapping or clipped labels.

:func:`text_problems` measures every visible text of a figure (figure texts, legends as
one box each, and per axes its titles, axis labels, offset texts, tick labels, texts,
legend and table cells) with the figure's renderer, as axis-aligned boxes. Used by
``tests/test_report_figures.py`` on every page of a report.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.text import Text
from matplotlib.transforms import Bbox

__all__ = ["TextItem", "TextProblem", "text_items", "text_problems", "describe"]


@dataclass(frozen=True)
class TextItem:
    """One visible text (or legend) of a figure and its extent in display pixels."""

    name: str
    """What it is: ``"x tick label '10' (axes 'heading error')"``, ``"legend (figure)"``."""
    bbox: Bbox
    axes: Axes | None
    """The axes it belongs to (None: a figure text or figure legend)."""
    in_frame: bool = False
    """A text placed in an axes' data or axes coordinates (checked against its frame)."""


@dataclass(frozen=True)
class TextProblem:
    """``kind`` is ``"overlap"`` (two items), ``"outside"`` (one) or ``"crosses axes"``
    (one, or the text and the frame of the other axes it reaches into)."""

    kind: str
    items: tuple[TextItem, ...]

    def __str__(self) -> str:
        return f"{self.kind}: " + " / ".join(i.name for i in self.items)


def _axes_name(ax: Axes) -> str:
    title = ax.get_title() or ax.get_title(loc="left") or ax.get_ylabel() or ax.get_xlabel()
    return f"axes '{title}'" if title else f"axes #{id(ax) % 10000}"


def _text_ok(t: Text) -> bool:
    return t.get_visible() and bool(t.get_text().strip())


def _ticks(axis: Axis, which: str) -> Iterator[tuple[str, Text]]:
    """The tick labels the axis draws: those of the ticks inside the view interval."""
    update = getattr(axis, "_update_ticks", None)
    ticks = update() if update is not None else [*axis.get_major_ticks(),
                                                  *axis.get_minor_ticks()]
    for tick in ticks:
        for lab in (tick.label1, tick.label2):
            if _text_ok(lab):
                yield f"{which} tick label '{lab.get_text()}'", lab


def text_items(fig: Figure) -> list[TextItem]:
    """Every visible text of the drawn figure ``fig`` with its extent [px]."""
    fig.draw_without_rendering()
    renderer = (fig.canvas if hasattr(fig.canvas, "get_renderer")
                else FigureCanvasAgg(fig)).get_renderer()
    out: list[TextItem] = []

    def add(name: str, artist: Artist, ax: Axes | None, in_frame: bool = False) -> None:
        # a Text's own extent: an Annotation's would include its arrow
        bb = (Text.get_window_extent(artist, renderer) if isinstance(artist, Text)
              else artist.get_window_extent(renderer))
        if bb.width <= 0 or bb.height <= 0 or not np.all(np.isfinite(bb.get_points())):
            return
        out.append(TextItem(name, bb, ax, in_frame))

    def add_legend(leg: Legend | None, ax: Axes | None, where: str) -> None:
        if leg is not None and leg.get_visible():
            add(f"legend ({where})", leg, ax)

    for t in fig.texts:
        if _text_ok(t):
            add(f"figure text '{_short(t.get_text())}'", t, None)
    for leg in fig.legends:
        add_legend(leg, None, "figure")
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        an = _axes_name(ax)
        for loc in ("left", "center", "right"):
            title = _title(ax, loc)
            if title is not None and _text_ok(title):
                add(f"title '{_short(title.get_text())}' ({an})", title, ax)
        if ax.axison:
            for which, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
                if not axis.get_visible():
                    continue
                if _text_ok(axis.label):
                    add(f"{which} label '{_short(axis.label.get_text())}' ({an})", axis.label, ax)
                off = axis.get_offset_text()
                if _text_ok(off):
                    add(f"{which} offset text ({an})", off, ax)
                for name, lab in _ticks(axis, which):
                    add(f"{name} ({an})", lab, ax)
        for t in ax.texts:
            if _text_ok(t):
                add(f"text '{_short(t.get_text())}' ({an})", t, ax,
                    in_frame=t.get_transform() is not fig.transFigure)
        add_legend(ax.get_legend(), ax, an)
        for tab in ax.tables:
            if not tab.get_visible():
                continue
            for (r, c), cell in tab.get_celld().items():
                txt = cell.get_text()
                if cell.get_visible() and _text_ok(txt):
                    add(f"table cell ({r}, {c}) '{_short(txt.get_text())}' ({an})", txt, ax)
    return out


def _title(ax: Axes, loc: str) -> Text | None:
    """The title artist at ``loc`` ("left", "center", "right"): a child of the axes not in
    ``ax.texts``, told apart from the other two by its horizontal alignment."""
    for child in ax.get_children():
        if (isinstance(child, Text) and child not in ax.texts
                and child.get_horizontalalignment() == loc
                and child.get_transform() == ax.title.get_transform()):
            return child
    return None


def _short(s: str, n: int = 40) -> str:
    s = " ".join(s.split())
    return s if len(s) <= n else s[: n - 3] + "..."


def _overlap(a: Bbox, b: Bbox, tol: float) -> bool:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w > tol and h > tol


def text_problems(fig: Figure, tol: float = 1.0) -> list[TextProblem]:
    """Overlapping texts, texts leaving the figure and texts crossing an axes' frame.

    ``"overlap"``: two texts whose boxes intersect by more than ``tol`` in both
    directions (tick labels that merely touch pass); ``"outside"``: a text leaving the
    figure; ``"crosses axes"``: a text drawn in an axes that lies partly outside its
    frame, or any text that reaches into the frame of another axes.

    Parameters
    ----------
    fig : Figure
        The figure; it is drawn (without rendering) to measure its texts.
    tol : float
        Pixels (at the figure's dpi) of overlap or overhang that are allowed.
    """
    items = text_items(fig)
    problems: list[TextProblem] = []
    page = fig.bbox
    for it in items:
        bb = it.bbox
        if (bb.x0 < page.x0 - tol or bb.y0 < page.y0 - tol or bb.x1 > page.x1 + tol
                or bb.y1 > page.y1 + tol):
            problems.append(TextProblem("outside", (it,)))
        if it.in_frame and it.axes is not None:
            frame = it.axes.patch.get_window_extent()
            inside = (bb.x0 >= frame.x0 - tol and bb.x1 <= frame.x1 + tol
                      and bb.y0 >= frame.y0 - tol and bb.y1 <= frame.y1 + tol)
            if not inside and _overlap(bb, frame, tol):
                problems.append(TextProblem("crosses axes", (it,)))
    frames = [(ax, ax.patch.get_window_extent()) for ax in fig.axes
              if ax.get_visible() and ax.axison and ax.patch.get_visible()]
    for it in items:
        for ax, frame in frames:
            if ax is not it.axes and _overlap(it.bbox, frame, tol):
                problems.append(TextProblem("crosses axes", (it, TextItem(
                    f"frame of {_axes_name(ax)}", frame, ax))))
    for i, a in enumerate(items):
        for b in items[i + 1:]:
            if _overlap(a.bbox, b.bbox, tol):
                problems.append(TextProblem("overlap", (a, b)))
    return problems


def describe(problems: list[TextProblem]) -> str:
    """One line per problem."""
    return "\n".join(str(p) for p in problems)
