"""Figures of time series: paths in the plane, errors on a log scale, wheel speeds, capacities.

Each function draws into a given axes from :class:`~qpguide.sim.result.SimResult`
objects read from disk.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from qpguide.sim.result import SimResult

__all__ = ["draw_paths", "draw_error", "draw_wheel_speeds", "draw_weights", "ERROR_FLOOR"]

ERROR_FLOOR = 1e-5
"""Errors below this are drawn at it (log scale) [m] or [rad]."""


def draw_paths(ax: Axes, runs: Sequence[tuple[SimResult, dict[str, Any]]]) -> None:
    """Reference and robot paths in the inertial plane [m].

    ``runs`` pairs each result with its ``plot`` style.
    """
    ref = runs[0][0]
    ax.plot(ref.ref_r[:, 0], ref.ref_r[:, 1], color="black", linewidth=2.2, alpha=0.35,
            label="reference $r_d$")
    for res, style in runs:
        ax.plot(res.pose[:, 0], res.pose[:, 1], **style)
    x0, y0 = ref.pose[0, 0], ref.pose[0, 1]
    ax.plot([x0], [y0], marker="o", color="black", markersize=5, linestyle="none",
            label="start")
    ax.plot([ref.ref_r[0, 0]], [ref.ref_r[0, 1]], marker="x", color="black", markersize=6,
            linestyle="none", label="$r_d(0)$")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_error(ax: Axes, runs: Sequence[tuple[SimResult, dict[str, Any]]], which: str,
               tol: float) -> None:
    """``e_r`` [m] or ``|e_phi|`` [rad] against time on a log scale, with the tolerance."""
    for res, style in runs:
        e = res.e_r if which == "e_r" else np.abs(res.e_phi)
        ax.semilogy(res.t, np.maximum(e, ERROR_FLOOR), **style)
    ax.axhline(tol, color="black", linestyle=":", linewidth=0.9, label=f"tolerance {tol:g}")
    unit = "m" if which == "e_r" else "rad"
    ax.set_ylabel(("$e_r$" if which == "e_r" else "$|e_\\phi|$") + f" [{unit}]")
    ax.set_ylim(bottom=ERROR_FLOOR * 0.5)
    ax.set_xlim(runs[0][0].t[0], runs[0][0].t[-1])


def draw_wheel_speeds(ax: Axes, res: SimResult, title: str) -> None:
    """Commanded wheel speeds [rad/s] against the limits.

    Off the kinematic plant the realised wheel speeds are drawn too (dotted).
    """
    tc = res.t[:-1]
    n = res.qdot_cmd.shape[1]
    realised = res.meta.get("plant", "kinematic") != "kinematic"
    for j in range(n):
        (line,) = ax.plot(tc, res.qdot_cmd[:, j], linewidth=0.9,
                          label=f"wheel {j}" + (" commanded" if realised else ""))
        if realised:
            ax.plot(tc, res.qdot[:, j], linewidth=1.4, linestyle=":", alpha=0.9,
                    color=line.get_color(), label=f"wheel {j} realised")
    for q in sorted(set(np.round(res.qdot_max, 9).tolist())):
        ax.axhline(q, color="#d62728", linestyle="--", linewidth=0.9)
        ax.axhline(-q, color="#d62728", linestyle="--", linewidth=0.9)
    peak = float(np.max(np.abs(res.qdot_cmd))) if res.qdot_cmd.size else 1.0
    top = max(peak, float(np.max(res.qdot_max))) * 1.12
    ax.set_ylim(-top, top)
    ax.set_xlim(res.t[0], res.t[-1])
    ax.set_title(title)
    ax.set_ylabel("qdot [rad/s]")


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
        with np.errstate(invalid="ignore"):
            w[(w == 0.0) & (c > 0.0)] = np.nan
        if np.any(np.isfinite(w)):
            ax.plot(tc, w, color=color, linewidth=1.0, label=f"weight {name}")
            drawn = True
        if np.any(np.isfinite(c)):
            ax.plot(tc, c, color=color, linewidth=0.9, linestyle="--",
                    label=f"capacity {name}")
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
