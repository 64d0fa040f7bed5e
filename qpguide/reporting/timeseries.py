"""Figures of time series: paths in the plane, errors on a log scale, wheel speeds, capacities.

Each function draws into a given axes from :class:`~qpguide.sim.result.SimResult`
objects read from disk. :func:`transient_end` decides, from the same data,
where the time axes of a scenario are cut.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from qpguide.reporting.style import ABS_E_PHI, E_R, QDOT, QDOT_MAX, log_axis, math_symbol, raster
from qpguide.sim.result import SimResult

__all__ = ["draw_paths", "draw_error", "draw_phase", "draw_wheel_speeds", "draw_weights",
           "transient_end", "time_window", "ERROR_FLOOR", "CONTEXT"]

ERROR_FLOOR = 1e-5
"""Errors below this are drawn at it (log scale) [m] or [rad]."""

CONTEXT: dict[str, Any] = {"color": "#c8c8c8", "linewidth": 0.7, "linestyle": "-",
                           "zorder": 1}
"""Style of the other laws drawn behind a panel of small multiples, for comparison."""

FINAL_BAND = math.log10(3.0)
"""An error is at its final level once it stays within a factor 3 of the largest value
it takes over the last tenth of the run."""


def _errors(res: SimResult) -> tuple[np.ndarray, np.ndarray]:
    return (np.maximum(res.e_r, ERROR_FLOOR), np.maximum(np.abs(res.e_phi), ERROR_FLOOR))


def _final_time(t: np.ndarray, e: np.ndarray, quiet: float = 0.0) -> float:
    """First time after which ``e`` stays within :data:`FINAL_BAND` of its final level,
    or below ``quiet`` (ripple well inside the tolerance is not an event)."""
    le = np.log10(e)
    tail = max(1, len(le) // 10)
    final = float(np.max(le[-tail:]))
    level = max(final + FINAL_BAND, math.log10(quiet) if quiet > 0 else -math.inf)
    # largest value from each instant to the end: monotone, robust to ripple
    ahead = np.maximum.accumulate(le[::-1])[::-1]
    above = np.nonzero(ahead > level)[0]
    return float(t[above[-1] + 1]) if above.size else float(t[0])


def transient_end(sims: Iterable[SimResult], settle: Iterable[float] = (),
                  tols: tuple[float, float] = (0.0, 0.0)) -> float:
    """The time [s] by which every run has settled and both errors reached their final level.

    ``settle`` are settling times of the metrics table (NaN: did not settle, ignored;
    such a run's error is then still changing, which the series show). Ripple below
    half the tolerances ``tols`` (position [m], heading [rad]) does not count.
    """
    t_end = 0.0
    for res in sims:
        for e, tol in zip(_errors(res), tols, strict=True):
            t_end = max(t_end, _final_time(res.t, e, 0.5 * tol))
    for s in settle:
        if math.isfinite(s):
            t_end = max(t_end, float(s))
    return t_end


def _nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that is >= x."""
    if x <= 0:
        return 0.0
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10**k >= x * (1 - 1e-12):
            return m * 10**k
    return 10.0 ** (k + 1)


def time_window(duration: float, event: float, margin: float = 1.25) -> tuple[float, bool]:
    """End of the time axes [s] and whether it cuts the run.

    ``margin`` times the time ``event`` where the last thing happens, rounded up to
    a round number; the whole run when that leaves less than a tenth out.
    """
    cut = _nice_ceil(max(margin * event, 1e-9))
    if cut >= 0.9 * duration:
        return duration, False
    return cut, True


def draw_paths(ax: Axes, runs: Sequence[tuple[SimResult, dict[str, Any]]],
               markers: bool = True) -> None:
    """Reference and robot paths in the inertial plane [m].

    ``runs`` pairs each result with its ``plot`` style.
    """
    ref = runs[0][0]
    ax.plot(ref.ref_r[:, 0], ref.ref_r[:, 1], color="black", linewidth=2.2, alpha=0.3,
            label="reference $r_d$", **{"zorder": 1, **raster(ax, len(ref.ref_r), 1)})
    for res, style in runs:
        ax.plot(res.pose[:, 0], res.pose[:, 1], **style, **raster(ax, len(res.pose), 2))
    if markers:
        x0, y0 = ref.pose[0, 0], ref.pose[0, 1]
        ax.plot([x0], [y0], marker="o", color="black", markersize=4, linestyle="none",
                label="start r(0)", zorder=5)
        ax.plot([ref.ref_r[0, 0]], [ref.ref_r[0, 1]], marker="x", color="black",
                markersize=5, linestyle="none", label="$r_d(0)$", zorder=5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_error(ax: Axes, runs: Sequence[tuple[SimResult, dict[str, Any]]], which: str,
               tol: float, context: Sequence[SimResult] = ()) -> None:
    """``e_r`` [m] or ``|e_phi|`` [rad] against time on a log scale, with the tolerance.

    ``context``: further runs drawn thin and grey behind (the other laws).
    """
    i = 0 if which == "e_r" else 1
    for res in context:
        ax.semilogy(res.t, _errors(res)[i], **{**CONTEXT, **raster(ax, len(res.t), 0)})
    for res, style in runs:
        ax.semilogy(res.t, _errors(res)[i], **style, **raster(ax, len(res.t), 2))
    ax.axhline(tol, color="black", linestyle=":", linewidth=0.9, label=f"tolerance {tol:g}")
    unit = "m" if which == "e_r" else "rad"
    ax.set_ylabel((E_R if which == "e_r" else ABS_E_PHI) + f" [{unit}]")
    ax.set_ylim(bottom=ERROR_FLOOR * 0.5)
    ax.set_xlim(runs[0][0].t[0], runs[0][0].t[-1])
    log_axis(ax.yaxis)


def draw_phase(ax: Axes, runs: Sequence[tuple[SimResult, dict[str, Any]]],
               tols: tuple[float, float], context: Sequence[SimResult] = ()) -> None:
    """``e_r`` against ``|e_phi|`` on log-log axes, with both tolerances.

    Time runs from the start (circle) towards the lower left; a law that settles
    the position first falls below the horizontal tolerance line while it is
    still right of the vertical one.
    """
    for res in context:
        e_r, e_phi = _errors(res)
        ax.loglog(e_phi, e_r, **{**CONTEXT, **raster(ax, len(e_r), 0)})
    for res, style in runs:
        e_r, e_phi = _errors(res)
        ax.loglog(e_phi, e_r, **style, **raster(ax, len(e_r), 2))
        ax.plot([e_phi[0]], [e_r[0]], marker="o", markersize=3.5, linestyle="none",
                color=style.get("color", "black"), zorder=4)
    ptol, htol = tols
    ax.axhline(ptol, color="black", linestyle=":", linewidth=0.9)
    ax.axvline(htol, color="black", linestyle=":", linewidth=0.9)
    ax.set_xlabel(ABS_E_PHI + " [rad]")
    ax.set_ylabel(E_R + " [m]")
    log_axis(ax.xaxis)
    log_axis(ax.yaxis)


def draw_wheel_speeds(ax: Axes, res: SimResult, title: str) -> None:
    """Commanded wheel speeds [rad/s] against the limits; wheels numbered 1..N.

    Off the kinematic plant the realised wheel speeds are drawn too (dotted).
    """
    tc = res.t[:-1]
    n = res.qdot_cmd.shape[1]
    realised = res.meta.get("plant", "kinematic") != "kinematic"
    for j in range(n):
        (line,) = ax.plot(tc, res.qdot_cmd[:, j], linewidth=0.9,
                          label=f"wheel {j + 1}" + (" commanded" if realised else ""),
                          **raster(ax, len(tc), 2))
        if realised:
            ax.plot(tc, res.qdot[:, j], linewidth=1.4, linestyle=":", alpha=0.9,
                    color=line.get_color(), label=f"wheel {j + 1} realised",
                    **raster(ax, len(tc), 3))
    for q in sorted(set(np.round(res.qdot_max, 9).tolist())):
        ax.axhline(q, color="#d62728", linestyle="--", linewidth=0.9)
        ax.axhline(-q, color="#d62728", linestyle="--", linewidth=0.9)
    peak = float(np.max(np.abs(res.qdot_cmd))) if res.qdot_cmd.size else 1.0
    top = max(peak, float(np.max(res.qdot_max))) * 1.12
    ax.set_ylim(-top, top)
    ax.set_xlim(res.t[0], res.t[-1])
    ax.set_title(title)
    ax.set_ylabel(QDOT + " [rad/s]")


LIMIT_LABEL = f"limit $\\pm${QDOT_MAX}"
"""Legend entry of the dashed wheel-limit lines."""

TASK_COLORS = {"rdot_d": "#1f77b4", "Kr e_r": "#ff7f0e", "phidot_d": "#2ca02c",
               "Kphi e_phi": "#d62728"}
"""One colour per task, whatever its rank in the priority order."""


def draw_weights(ax: Axes, res: SimResult, title: str) -> bool:
    """Task weights (solid) and capacities (dashed, fraction of the limit) against time.

    A weight of 0 under a positive capacity only happens for a task that is
    zero (``sigma(0, c) = 0``, eq. (31)); such samples are not drawn, so a
    converged error does not show as a weight flickering between 0 and 1.
    Returns False (and writes a note into the panel) when the law has neither.
    """
    tc = res.t[:-1]
    drawn = False
    spare = ("#9467bd", "#8c564b", "#e377c2", "#17becf")
    for i, name in enumerate(res.task_names):
        w = res.weights[:, i].copy()
        c = res.capacities[:, i]
        color = TASK_COLORS.get(name, spare[i % len(spare)])
        sym = math_symbol(name)
        with np.errstate(invalid="ignore"):
            w[(w == 0.0) & (c > 0.0)] = np.nan
        if np.any(np.isfinite(w)):
            ax.plot(tc, w, color=color, linewidth=1.0, label=f"weight of {sym}",
                    **raster(ax, len(tc), 2))
            drawn = True
        if np.any(np.isfinite(c)):
            ax.plot(tc, c, color=color, linewidth=0.9, linestyle="--",
                    label=f"capacity of {sym}", **raster(ax, len(tc), 3))
            drawn = True
    ax.set_title(title)
    ax.set_xlim(res.t[0], res.t[-1])
    if not drawn:
        ax.text(0.5, 0.5, "this law has no task weights\nor capacities", ha="center",
                va="center", transform=ax.transAxes, fontsize=8, color="#555555")
        ax.set_yticks([])
        return False
    ax.set_ylim(-0.05, 1.1)
    ax.set_ylabel("weight, capacity [-]")
    return True
