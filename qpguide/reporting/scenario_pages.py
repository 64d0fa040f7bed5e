"""Per-scenario pages (paths and errors, error phase, wheel speeds, task weights; random
initial conditions), one column or panel per law family, the other laws grey behind."""

from __future__ import annotations

import inspect
import math
import textwrap
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from qpguide.reporting import tables as tb
from qpguide.reporting.layout import footer, grid, hide_unused, page, tolerances
from qpguide.reporting.results import Results
from qpguide.reporting.style import (
    ABS_E_PHI,
    E_PHI,
    E_R,
    PEAK_RATIO,
    VariantStyle,
    family_of,
    log_axis,
    raster,
    variant_name,
)
from qpguide.reporting.timeseries import (
    CONTEXT,
    ERROR_FLOOR,
    LIMIT_LABEL,
    draw_error,
    draw_paths,
    draw_phase,
    draw_weights,
    draw_wheel_speeds,
    time_window,
    transient_end,
)
from qpguide.sim.result import SimResult

__all__ = ["paths_page", "phase_page", "wheels_page", "weights_page", "random_pages"]

Run = tuple[tb.Row, SimResult, dict[str, Any]]
DrawRun = Callable[[Axes, tb.Row, SimResult, dict[str, Any]], None]

NOTE: dict[str, Any] = {"fontsize": 7, "color": "#333333"}
NOTE_CHARS = 140
"""Characters per line of a page note: it ends left of the footer (bottom right)."""


def _note(fig: Figure, text: str, x: float = 0.06) -> float:
    """A note at the bottom left, wrapped clear of the footer; returns the figure y of its top."""
    lines = textwrap.wrap(text, NOTE_CHARS)
    fig.text(x, 0.012, "\n".join(lines), va="bottom", linespacing=1.25, **NOTE)
    return 0.012 + len(lines) * 7 * 1.25 * 1.15 / (72 * fig.get_figheight()) + 0.006


def _scenario_runs(res: Results, rows: Sequence[tb.Row],
                   styles: dict[tuple[str, str], VariantStyle]) -> list[Run]:
    """The successful runs that kept a time series, with their plot styles, grouped by law
    family."""
    runs = [(r, res.run(r["run_id"]), dict(styles[tb.variant(r)])) for r in tb.successful(rows)
            if res.has_series(r["run_id"])]
    return [run for family in _families(runs).values() for run in family]


def _top(fig: Figure, artist: Any) -> float:
    """Figure height (0..1) of the top of a drawn legend or text."""
    return float(artist.get_window_extent().y1 / fig.bbox.height)


AXIS_ROOM = 0.07
"""Figure height kept under the lowest axes for its tick labels and x label."""


def _family(r: tb.Row) -> str:
    return family_of(str(r.get("controller", r["label"])), str(r["priority"]))


def _families(runs: Sequence[Run]) -> dict[str, list[Run]]:
    return tb.group_rows(runs, lambda run: _family(run[0]))


Window = tuple[float, float, bool, float, float]


def _window(runs: Sequence[Run], tols: tuple[float, float]) -> Window:
    """``(t0, t1, cut, event, duration)``: the time axes of a scenario, from its runs;
    ``event``: the time by which every run settled, reached its final error level and
    stopped limiting its command."""
    sims = [sim for _, sim, _ in runs]
    settle = [float(r[c]) for r, _, _ in runs for c in ("settle_position", "settle_heading")]
    for sim in sims:
        sat = np.nonzero(sim.saturated)[0]
        if sat.size:
            settle.append(float(sim.t[min(sat[-1] + 1, len(sim.t) - 1)]))
    event = transient_end(sims, settle, tols)
    t0 = float(sims[0].t[0])
    duration = max(float(s.t[-1]) for s in sims)
    t1, cut = time_window(duration - t0, event - t0)
    return t0, t0 + t1, cut, event, duration


def _window_note(t0: float, t1: float, cut: bool, event: float, duration: float,
                 saturation: bool = True) -> str:
    if not cut:
        return f"Time axes: the whole run ({duration:g} s; the errors change until its end)."
    what = ("settled, reached its final error level and stopped saturating" if saturation
            else "settled and reached its final error level")
    return (f"Time axes cut at {t1 - t0:g} s of {duration:g} s: every run has {what} by "
            f"t = {event:.3g} s (the rest of the run is flat).")


def _family_title(name: str, runs: Sequence[Run]) -> str:
    if name == "no task priority":
        return name
    labels = list(dict.fromkeys(r["label"] for r, _, _ in runs))
    if labels == [name]:
        return name
    # one line per few labels, so that the titles of neighbouring columns never meet
    return "\n".join(textwrap.wrap(f"{name}: {', '.join(labels)}", 30))


def _legend_column(fig: Figure, ax: Axes, runs: Sequence[Run]) -> Any:
    """The laws of one column, in a legend centred under it (placed by the caller)."""
    handles = [Line2D([], [], **{k: v for k, v in st.items() if k != "label"})
               for _, _, st in runs]
    labels = [st["label"] for _, _, st in runs]
    box = ax.get_position()
    return fig.legend(handles, labels, loc="upper center",
                      bbox_to_anchor=(box.x0 + box.width / 2, 0.5), ncol=1, frameon=False,
                      fontsize=7, handlelength=2.2, borderaxespad=0.0)


def _square_limits(runs: Sequence[Run]) -> tuple[tuple[float, float], tuple[float, float]]:
    xs = np.concatenate([np.concatenate([s.pose[:, 0], s.ref_r[:, 0]]) for _, s, _ in runs])
    ys = np.concatenate([np.concatenate([s.pose[:, 1], s.ref_r[:, 1]]) for _, s, _ in runs])
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    pad = 0.05 * max(float(np.ptp(xs)), float(np.ptp(ys)), 1e-3)
    return ((float(xs.min()) - pad, float(xs.max()) + pad),
            (float(ys.min()) - pad, float(ys.max()) + pad))


def _column_grid(n: int, max_cols: int = 6) -> list[list[int]]:
    """Indices of the families drawn in each column (at most ``max_cols`` columns)."""
    per = math.ceil(n / max_cols)
    return [list(range(i, min(n, i + per))) for i in range(0, n, per)]


def paths_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[tb.Row],
               styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    """Paths, ``e_r`` and ``|e_phi|``: one column per law family, the others grey behind."""
    runs = _scenario_runs(res, rows, styles)
    if not runs:
        return None
    ptol, htol = tolerances(res)
    fams = _families(runs)
    names = list(fams)
    cols = _column_grid(len(names))
    col_runs = [[run for i in c for run in fams[names[i]]] for c in cols]
    col_title = [" / ".join(_family_title(names[i], fams[names[i]]) for i in c) for c in cols]
    window = _window(runs, (ptol, htol))
    fig = page("Paths and errors", tb.scenario_title(key))
    nc = len(cols)
    gs = fig.add_gridspec(2, nc, left=0.055, right=0.99, top=0.885, bottom=0.25,
                          height_ratios=(1.55, 2.0), hspace=0.2, wspace=0.08)
    xlim, ylim = _square_limits(runs)
    ax_r0: Axes | None = None
    ax_p0: Axes | None = None
    col_axes: list[Axes] = []
    for j, crs in enumerate(col_runs):
        axp = fig.add_subplot(gs[0, j])
        ge = gs[1, j].subgridspec(2, 1, hspace=0.1)
        draw_paths(axp, [(sim, st) for _, sim, st in crs])
        axp.set_xlim(*xlim)
        axp.set_ylim(*ylim)
        axp.set_aspect("equal", adjustable="box")
        axp.set_title(col_title[j], fontsize=8.5)
        others = [sim for r, sim, _ in runs if all(r is not c[0] for c in crs)]
        ax_r = fig.add_subplot(ge[0], sharex=ax_r0, sharey=ax_r0)
        ax_phi = fig.add_subplot(ge[1], sharex=ax_r0 if ax_r0 is not None else ax_r,
                                 sharey=ax_p0)
        draw_error(ax_r, [(sim, st) for _, sim, st in crs], "e_r", ptol, others)
        draw_error(ax_phi, [(sim, st) for _, sim, st in crs], "e_phi", htol, others)
        ax_r.tick_params(labelbottom=False)
        ax_phi.set_xlabel("t [s]")
        if j > 0:
            for ax in (axp, ax_r, ax_phi):
                ax.set_ylabel("")
                ax.tick_params(labelleft=False)
        ax_r0 = ax_r0 if ax_r0 is not None else ax_r
        ax_p0 = ax_p0 if ax_p0 is not None else ax_phi
        col_axes.append(ax_phi)
    assert ax_r0 is not None
    ax_r0.set_xlim(*window[:2])
    common = [
        Line2D([], [], color="black", linewidth=2.2, alpha=0.3),
        Line2D([], [], marker="o", color="black", markersize=4, linestyle="none"),
        Line2D([], [], marker="x", color="black", markersize=5, linestyle="none"),
        Line2D([], [], color="black", linestyle=":", linewidth=0.9),
        Line2D([], [], **CONTEXT),
    ]
    note = (f"Errors on log scales, below {ERROR_FLOOR:g} drawn at it. "
            + _window_note(*window))
    if any(r.get("lowlevel") == "pid" and r.get("plant_type") == "dynamic" for r in rows):
        note += " " + PID_REVERSAL_NOTE
    top = _note(fig, note, x=0.055)
    leg = fig.legend(common, ["reference $r_d$", "start r(0)", "$r_d(0)$",
                              f"tolerance ({E_R}: {ptol:g} m, {ABS_E_PHI}: {htol:g} rad)",
                              "the other laws"],
                     loc="lower left", bbox_to_anchor=(0.05, top), ncol=5, frameon=False,
                     fontsize=7, borderaxespad=0.0)
    legs = [_legend_column(fig, ax, crs) for ax, crs in zip(col_axes, col_runs, strict=True)]
    y = (_top(fig, leg) + 0.01
         + float(max(lg.get_window_extent().height for lg in legs) / fig.bbox.height))
    for ax, lg in zip(col_axes, legs, strict=True):
        box = ax.get_position()
        lg.set_bbox_to_anchor((box.x0 + box.width / 2, y), transform=fig.transFigure)
    gs.update(bottom=y + AXIS_ROOM)
    # GridSpec.update moves only the axes of gs itself, not those of its sub-gridspecs
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        if spec is not None:
            ax.set_position(spec.get_position(fig))
    footer(fig, res, "paths and errors")
    return fig


def phase_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[tb.Row],
               styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    """``e_r`` against ``|e_phi|`` (log-log), one panel per law family: which task settles first."""
    runs = _scenario_runs(res, rows, styles)
    if not runs:
        return None
    ptol, htol = tolerances(res)
    fams = _families(runs)
    nr, nc = grid(len(fams))
    fig = page(f"Error phase: {E_R} against {ABS_E_PHI}", tb.scenario_title(key))
    axes = fig.subplots(nr, nc, squeeze=False, sharex=True, sharey=True)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.15, hspace=0.32,
                        wspace=0.1)
    for i, (name, frs) in enumerate(fams.items()):
        ax = axes[i // nc][i % nc]
        others = [sim for r, sim, _ in runs if _family(r) != name]
        draw_phase(ax, [(sim, st) for _, sim, st in frs], (ptol, htol), others)
        ax.set_title(_family_title(name, frs))
        ax.legend(loc="best", fontsize=6.5, framealpha=0.85)
    hide_unused(axes, len(fams), nr, nc)
    lo = ERROR_FLOOR * 0.5
    axes[0][0].set_xlim(left=lo)
    axes[0][0].set_ylim(bottom=lo)
    for i in range(len(fams)):
        ax = axes[i // nc][i % nc]
        if i % nc:
            ax.set_ylabel("")
        ax.set_xlabel("" if i + nc < len(fams) else ABS_E_PHI + " [rad]")
        ax.fill_between([lo, htol], lo, ptol, color="#2ca02c", alpha=0.1, linewidth=0,
                        zorder=0)
    _finish(fig, res, "Each run goes from its start (circle) towards the lower left. A path "
            "that falls below the horizontal line while right of the vertical one settled "
            "the position first (position error in tolerance, heading error not); one that "
            "crosses the vertical line first settled the heading first. Errors below "
            f"{ERROR_FLOOR:g} are drawn at it.",
            [Line2D([], [], color="black", linestyle=":", linewidth=0.9),
             Line2D([], [], marker="o", color="black", markersize=3.5, linestyle="none"),
             Line2D([], [], **CONTEXT)],
            [f"tolerances ({E_R}: {ptol:g} m, {ABS_E_PHI}: {htol:g} rad; both met: green)",
             "start", "the other laws"], "error phase", x=0.07, loc="lower left", ncol=3)
    return fig


def _finish(fig: Figure, res: Results, note: str, handles: Sequence[Any],
            labels: Sequence[str], section: str, x: float = 0.06, at: float | None = None,
            **legend: Any) -> None:
    """The note at the bottom left from ``x``, the legend above it (its left or centre at
    ``at``, default ``x``), the axes above both, and the footer."""
    top = _note(fig, note, x=x)
    leg = fig.legend(handles, labels, frameon=False, borderaxespad=0.0,
                     bbox_to_anchor=(x if at is None else at, top), **legend)
    fig.subplots_adjust(bottom=_top(fig, leg) + AXIS_ROOM)
    footer(fig, res, section)


def _run_grid(res: Results, key: tuple[str, str, str, str], title: str, runs: Sequence[Run],
              window: Window, draw: DrawRun, sharey: bool, **adjust: float
              ) -> tuple[Figure, Any]:
    """A page with one panel per run (``draw(ax, row, sim, style)``), sharing the time axis
    ``window``; returns the page and its axes."""
    nr, nc = grid(len(runs))
    fig = page(title, tb.scenario_title(key))
    axes = fig.subplots(nr, nc, squeeze=False, sharex=True, sharey=sharey)
    fig.subplots_adjust(left=0.06, right=0.98, **adjust)
    for i, (r, sim, st) in enumerate(runs):
        ax = axes[i // nc][i % nc]
        draw(ax, r, sim, st)
        if i % nc:
            ax.set_ylabel("")
    axes[0][0].set_xlim(*window[:2])
    hide_unused(axes, len(runs), nr, nc)
    for j in range(len(runs)):
        if j + nc >= len(runs):
            axes[j // nc][j % nc].set_xlabel("t [s]")
    return fig, axes


def wheels_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[tb.Row],
                styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    runs = _scenario_runs(res, rows, styles)
    if not runs:
        return None
    window = _window(runs, tolerances(res))

    def draw(ax: Axes, r: tb.Row, sim: SimResult, st: dict[str, Any]) -> None:
        draw_wheel_speeds(ax, sim, f"{st['label']}\n{PEAK_RATIO} = {r['max_bound_ratio']:.2f}")

    fig, axes = _run_grid(res, key, "Wheel speeds against the limits", runs, window, draw,
                          False, top=0.88, bottom=0.15, hspace=0.62, wspace=0.28)
    handles, labels = axes[0][0].get_legend_handles_labels()
    handles.append(Line2D([], [], color="#d62728", linestyle="--", linewidth=0.9))
    labels.append(LIMIT_LABEL)
    _finish(fig, res, "Solid: the commanded speed of each wheel (numbered 1..N as on the "
            "robot page); dashed red: its limit. " + _window_note(*window), handles, labels,
            "wheel speeds", loc="lower left", ncol=min(len(labels), 7))
    return fig


WEIGHTS_NOTE = (
    "Weight (docs/method.md section 8): for sigma, the factor of each task in eq. (33) "
    "(tasks in decreasing priority, eqs. (38)-(41) or (47)-(50)); for exact, the factor the "
    "command applies to the task; for scale, the common factor; for lexqp, the fraction of a "
    "level's desired velocity the command achieves, clipped to [0, 1] (the raw ratio is "
    "unbounded as the level's demand vanishes). A task below 1e-12 of the wheel limit is idle: "
    "weight 0 for sigma and exact (eq. (31) gives it 0; before, round-off ratios made it "
    "flicker), a gap for lexqp (below 1e-6, the solver's accuracy). Capacity: c\u2c7c of "
    "eq. (34) (sigma) or the headroom left on the most loaded wheel (exact), as a fraction "
    "of the wheel limit; a zero weight under a positive capacity is not drawn.")
"""The note of the weights page: what "weight" means for each law."""

PID_REVERSAL_NOTE = (
    "PID wheel loops: the short error spikes 0.2 s after each wheel-speed reversal come from "
    "Coulomb friction (they vanish with dynamics.wheel.coulomb_friction = 0).")
"""The note of a no-slip dynamic-plant paths page with PID wheel loops: the cause of the
periodic error spikes (measured there; on contact physics they are lost in the chatter)."""


def weights_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[tb.Row],
                 styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    all_runs = _scenario_runs(res, rows, styles)
    runs = [x for x in all_runs
            if np.any(np.isfinite(x[1].weights)) or np.any(np.isfinite(x[1].capacities))]
    if not runs:
        return None
    window = _window(all_runs, tolerances(res))
    without = [variant_name(*tb.variant(r)) for r in rows if r["status"] == "ok"
               and variant_name(*tb.variant(r)) not in {st["label"] for _, _, st in runs}]
    legend: dict[str, Any] = {}

    def draw(ax: Axes, r: tb.Row, sim: SimResult, st: dict[str, Any]) -> None:
        draw_weights(ax, sim, st["label"])
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(lab, h)

    fig, _ = _run_grid(res, key, "Task weights and capacities", runs, window, draw, True,
                       top=0.89, bottom=0.2, hspace=0.45, wspace=0.1)
    order = sorted(legend, key=lambda lab: (lab.startswith("capacity"), lab))
    note = WEIGHTS_NOTE + " " + _window_note(*window)
    if without:
        note += f" Not shown (no weights or capacities): {', '.join(without)}."
    _finish(fig, res, note, [legend[k] for k in order], order, "weights and capacities",
            at=0.5, loc="lower center", ncol=4)
    return fig


# ---------------------------------------------------------------- random initial conditions

_HORIZONTAL: dict[str, Any] = (
    {"orientation": "horizontal"} if "orientation" in inspect.signature(Axes.boxplot).parameters
    else {"vert": False})
"""Horizontal boxes (law names read horizontally), for every supported matplotlib."""


def random_pages(res: Results, key: tuple[str, str, str, str], rows: Sequence[tb.Row],
                 styles: dict[tuple[str, str], VariantStyle]) -> Iterator[Figure]:
    groups = tb.group_rows(rows, tb.variant)
    names = [variant_name(*v) for v in groups]
    fig = page(f"Settling times over {len({r['initial'] for r in rows})} random initial "
                "conditions", tb.scenario_title(key))
    axes = fig.subplots(1, 2, sharey=True)
    fig.subplots_adjust(left=0.2, right=0.98, top=0.88, bottom=0.12, wspace=0.06)
    for ax, col, what in ((axes[0], "settle_position", f"position error {E_R}"),
                          (axes[1], "settle_heading", f"heading error {E_PHI}")):
        data, ticks = [], []
        for rs, name in zip(groups.values(), names, strict=True):
            vals = [r[col] for r in rs if r["status"] == "ok" and not math.isnan(r[col])]
            data.append(vals if vals else [math.nan])
            ticks.append(f"{name}: {len(vals)}/{len(rs)} settled")
        bp = ax.boxplot(data, patch_artist=True, widths=0.6, **_HORIZONTAL,
                        medianprops={"color": "black", "linewidth": 1.8,
                                     "solid_capstyle": "butt"},
                        flierprops={"marker": "o", "markersize": 3.5,
                                    "markerfacecolor": "none"})
        for patch, v in zip(bp["boxes"], groups, strict=True):
            _box_style(patch, styles[v]["color"], v[1])
        for med in bp["medians"]:
            med.set_zorder(5)
        ax.set_yticks(range(1, len(ticks) + 1), ticks, fontsize=7)
        ax.set_xlabel("settling time [s]")
        ax.set_title(f"settling time of the {what}")
    axes[0].invert_yaxis()
    axes[1].tick_params(labelleft=False)
    prios = list(dict.fromkeys(v[1] for v in groups))
    keys = [Patch(label=f"{p} priority" if p != "none" else "no task priority")
            for p in prios]
    for key_patch, p in zip(keys, prios, strict=True):
        _box_style(key_patch, "#999999", p)
    top = _note(fig, "Boxes: quartiles over the runs that settled (hatched: heading priority), "
                "black line: the median; whiskers 1.5 IQR; circles: outliers. Runs that did not "
                "settle by the end are counted under each box, not drawn.", x=0.07)
    fig.legend(handles=keys, loc="lower left", bbox_to_anchor=(0.07, top), ncol=len(keys),
               frameon=False, fontsize=7, borderaxespad=0.0)
    footer(fig, res, "settling times")
    yield fig
    if any(res.has_series(r["run_id"]) for r in rows if r["status"] == "ok"):
        yield _envelope_page(res, key, groups, styles)


HATCH = {"heading": "///"}
"""Hatch of a box by the run's priority (the others plain)."""
HATCH_COLOR = "#222222"


def _box_style(patch: Patch, color: str, priority: str) -> None:
    """A translucent box of the law's colour, hatched (:data:`HATCH`) under heading
    priority in a colour of its own (of the fill's colour it would vanish in the PDF)."""
    patch.set_facecolor(to_rgba(color, 0.45))
    patch.set_edgecolor(color)
    patch.set_hatch(HATCH.get(priority, ""))
    patch.set_hatchcolor(HATCH_COLOR)


def _error_series(res: Results, rows: Sequence[tb.Row], tols: tuple[float, float]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(t, e_r, |e_phi|, event)``: the first run's time, every run's errors (a row each)
    and their :func:`transient_end`; each run is released once copied (10^4 runs fit)."""
    e_r: list[np.ndarray] = []
    abs_e_phi: list[np.ndarray] = []
    event = transient_end((), [float(r[c]) for r in rows
                               for c in ("settle_position", "settle_heading")], tols)
    t = np.zeros(0)
    for i, r in enumerate(rows):
        sim = res.run(r["run_id"])
        if i == 0:
            t = np.array(sim.t)
        event = max(event, transient_end([sim], (), tols))
        e_r.append(np.array(sim.e_r))
        abs_e_phi.append(np.abs(sim.e_phi))
        del sim
        res.forget()
    return t, np.array(e_r), np.array(abs_e_phi), event


def _envelope_page(res: Results, key: tuple[str, str, str, str],
                   groups: dict[tuple[str, str], list[tb.Row]],
                   styles: dict[tuple[str, str], VariantStyle]) -> Figure:
    """Per law: median and 10-90 % band of ``e_r`` and ``|e_phi|`` over the random runs."""
    ptol, htol = tolerances(res)
    fig = page("Error envelopes over the random initial conditions", tb.scenario_title(key))
    nr, nc = grid(len(groups))
    axes = fig.subplots(nr, nc, squeeze=False, sharex=True, sharey=True)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.14, hspace=0.4, wspace=0.12)
    event = 0.0
    t_all = None
    for i, (v, rs) in enumerate(groups.items()):
        ax = axes[i // nc][i % nc]
        ok = [r for r in rs if r["status"] == "ok" and res.has_series(r["run_id"])]
        if not ok:
            ax.text(0.5, 0.5, "no successful run with a time series", ha="center",
                    transform=ax.transAxes)
            continue
        t_all, e_r, abs_e_phi, end = _error_series(res, ok, (ptol, htol))
        event = max(event, end)
        for arr, color, lab, tol in ((e_r, "#1f77b4", f"{E_R} [m]", ptol),
                                     (abs_e_phi, "#d62728", f"{ABS_E_PHI} [rad]", htol)):
            arr = np.maximum(arr, ERROR_FLOOR)
            ax.fill_between(t_all, np.percentile(arr, 10, axis=0),
                            np.percentile(arr, 90, axis=0), color=color, alpha=0.18,
                            linewidth=0, **raster(ax, len(t_all), 1))
            ax.semilogy(t_all, np.median(arr, axis=0), color=color, label=f"{lab}: median",
                        **raster(ax, len(t_all), 2))
            ax.axhline(tol, color=color, linestyle=":", linewidth=0.8)
        log_axis(ax.yaxis)
        ax.set_title(f"{styles[v]['label']} ({len(ok)} runs)")
    hide_unused(axes, len(groups), nr, nc)
    note = "Shaded: 10-90 % of the runs at each time; dotted: the tolerances."
    if t_all is not None:
        t0 = float(t_all[0])
        duration = float(t_all[-1]) - t0
        t1, cut = time_window(duration, event - t0)
        axes[0][0].set_xlim(t0, t0 + t1)
        axes[0][0].set_ylim(bottom=ERROR_FLOOR * 0.5)
        note += " " + _window_note(t0, t0 + t1, cut, event, duration, saturation=False)
    for row in axes:
        row[0].set_ylabel("error [m] / [rad]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    _finish(fig, res, note, handles, labels, "error envelopes", x=0.07, at=0.5,
            loc="lower center", ncol=2)
    return fig
