"""Per-scenario pages: paths and errors, wheel speeds, task weights; random initial conditions."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from qpguide.reporting import tables as tb
from qpguide.reporting.layout import footer, grid, hide_unused, page, tolerances
from qpguide.reporting.results import Results
from qpguide.reporting.style import VariantStyle, variant_name
from qpguide.reporting.timeseries import (
    ERROR_FLOOR,
    draw_error,
    draw_paths,
    draw_weights,
    draw_wheel_speeds,
)

__all__ = ["paths_page", "wheels_page", "weights_page", "random_pages"]

Row = dict[str, Any]


def _scenario_runs(res: Results, rows: Sequence[Row], styles: dict[tuple[str, str], VariantStyle]
                   ) -> list[tuple[Row, Any, dict[str, Any]]]:
    out = []
    for r in rows:
        if r["status"] != "ok":
            continue
        out.append((r, res.run(r["run_id"]), dict(styles[tb.variant(r)])))
    return out



def paths_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[Row],
               styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    runs = _scenario_runs(res, rows, styles)
    if not runs:
        return None
    ptol, htol = tolerances(res)
    fig = page("Paths and errors", tb.scenario_title(key))
    axp = fig.add_axes((0.05, 0.20, 0.40, 0.70))
    draw_paths(axp, [(sim, st) for _, sim, st in runs])
    axp.set_title("paths in the plane (robot reference point c)")
    ax_r = fig.add_axes((0.53, 0.58, 0.44, 0.32))
    ax_phi = fig.add_axes((0.53, 0.20, 0.44, 0.32), sharex=ax_r)
    draw_error(ax_r, [(sim, st) for _, sim, st in runs], "e_r", ptol)
    draw_error(ax_phi, [(sim, st) for _, sim, st in runs], "e_phi", htol)
    ax_r.set_title(f"position error (log scale; below {ERROR_FLOOR:g} drawn at it)")
    ax_phi.set_title("heading error (log scale)")
    ax_phi.set_xlabel("t [s]")
    handles, labels = axp.get_legend_handles_labels()
    h2, l2 = ax_r.get_legend_handles_labels()
    handles += [h for h, lab in zip(h2, l2, strict=True) if lab.startswith("tolerance")]
    labels += ["tolerance (settling)"]
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)),
               bbox_to_anchor=(0.5, 0.015), frameon=False)
    footer(fig, res, "paths and errors")
    return fig


def wheels_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[Row],
                styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    runs = _scenario_runs(res, rows, styles)
    if not runs:
        return None
    nr, nc = grid(len(runs))
    fig = page("Wheel speeds against the limits", tb.scenario_title(key))
    axes = fig.subplots(nr, nc, squeeze=False, sharex=True)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.88, bottom=0.12, hspace=0.55, wspace=0.28)
    for i, (r, sim, st) in enumerate(runs):
        ax = axes[i // nc][i % nc]
        ratio = r["max_bound_ratio"]
        draw_wheel_speeds(ax, sim, f"{st['label']}\nmax |qdot|/qmax = {ratio:.2f}")
    hide_unused(axes, len(runs), nr, nc)
    handles, labels = axes[0][0].get_legend_handles_labels()
    handles.append(axes[0][0].get_lines()[-1])
    labels.append("limit +-qdot_max")
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 7), frameon=False,
               bbox_to_anchor=(0.5, 0.01))
    footer(fig, res, "wheel speeds")
    return fig


def weights_page(res: Results, key: tuple[str, str, str, str], rows: Sequence[Row],
                 styles: dict[tuple[str, str], VariantStyle]) -> Figure | None:
    runs = [x for x in _scenario_runs(res, rows, styles)
            if np.any(np.isfinite(x[1].weights)) or np.any(np.isfinite(x[1].capacities))]
    if not runs:
        return None
    without = [variant_name(*tb.variant(r)) for r in rows if r["status"] == "ok"
               and variant_name(*tb.variant(r)) not in {st["label"] for _, _, st in runs}]
    nr, nc = grid(len(runs))
    fig = page("Task weights and capacities", tb.scenario_title(key))
    axes = fig.subplots(nr, nc, squeeze=False, sharex=True)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.89, bottom=0.2, hspace=0.45, wspace=0.25)
    legend: dict[str, Any] = {}
    for i, (_r, sim, st) in enumerate(runs):
        ax = axes[i // nc][i % nc]
        draw_weights(ax, sim, st["label"])
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(lab, h)
    hide_unused(axes, len(runs), nr, nc)
    order = sorted(legend, key=lambda lab: (lab.startswith("capacity"), lab))
    fig.legend([legend[k] for k in order], order, loc="lower center", ncol=4, frameon=False,
               bbox_to_anchor=(0.5, 0.05))
    note = ("Weight: the factor of each task in eq. (33) (tasks in decreasing priority, eqs. "
            "(38)-(41) or (47)-(50)); capacity: c_j of eq. (34) as a fraction of the wheel "
            "limit. The weight of a task that is zero is not drawn (eq. (31) gives it 0).")
    if without:
        note += f" Not shown (no weights or capacities): {', '.join(without)}."
    fig.text(0.06, 0.012, textwrap.fill(note, 170), fontsize=7, color="#333333")
    footer(fig, res, "weights and capacities")
    return fig


# ---------------------------------------------------------------- random initial conditions

def random_pages(res: Results, key: tuple[str, str, str, str], rows: Sequence[Row],
                 styles: dict[tuple[str, str], VariantStyle]) -> Iterator[Figure]:
    groups: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        groups.setdefault(tb.variant(r), []).append(r)
    names = [variant_name(*v) for v in groups]
    fig = page(f"Settling times over {len({r['initial'] for r in rows})} random initial "
                "conditions", tb.scenario_title(key))
    axes = fig.subplots(1, 2)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.28, wspace=0.18)
    for ax, col, what in ((axes[0], "settle_position", "position error $e_r$"),
                          (axes[1], "settle_heading", "heading error $e_\\phi$")):
        data, ticks = [], []
        for rs, name in zip(groups.values(), names, strict=True):
            vals = [r[col] for r in rs if r["status"] == "ok" and not math.isnan(r[col])]
            data.append(vals if vals else [math.nan])
            ticks.append(f"{name}\n{len(vals)}/{len(rs)} settled")
        bp = ax.boxplot(data, patch_artist=True, widths=0.6)
        for patch, v in zip(bp["boxes"], groups, strict=True):
            patch.set_facecolor(styles[v]["color"])
            patch.set_alpha(0.45)
            if v[1] == "heading":
                patch.set_hatch("///")
        ax.set_xticks(range(1, len(ticks) + 1), ticks, rotation=35, ha="right", fontsize=6.5)
        ax.set_ylabel("settling time [s]")
        ax.set_title(f"settling time of the {what}")
    fig.text(0.07, 0.02, textwrap.fill(
        "Boxes: quartiles over the runs that settled (hatched: heading priority); whiskers "
        "1.5 IQR; circles: outliers. Runs that did not settle by the end are counted under "
        "each box, not drawn.", 170),
        fontsize=7)
    footer(fig, res, "settling times")
    yield fig
    yield _envelope_page(res, key, groups, styles)


def _envelope_page(res: Results, key: tuple[str, str, str, str],
                   groups: dict[tuple[str, str], list[Row]],
                   styles: dict[tuple[str, str], VariantStyle]) -> Figure:
    """Per law: median and 10-90 % band of ``e_r`` and ``|e_phi|`` over the random runs."""
    ptol, htol = tolerances(res)
    fig = page("Error envelopes over the random initial conditions", tb.scenario_title(key))
    nr, nc = grid(len(groups))
    axes = fig.subplots(nr, nc, squeeze=False, sharex=True, sharey=True)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.14, hspace=0.4, wspace=0.12)
    t_end = 0.0
    t_all = None
    for i, (v, rs) in enumerate(groups.items()):
        ax = axes[i // nc][i % nc]
        ok = [r for r in rs if r["status"] == "ok"]
        for r in ok:
            t_end = max(t_end, _finite(r["settle_position"]), _finite(r["settle_heading"]))
        if not ok:
            ax.text(0.5, 0.5, "no successful run", ha="center", transform=ax.transAxes)
            continue
        sims = [res.run(r["run_id"]) for r in ok]
        t_all = sims[0].t
        for arr, color, lab, tol in (
                (np.array([s.e_r for s in sims]), "#1f77b4", "$e_r$ [m]", ptol),
                (np.array([np.abs(s.e_phi) for s in sims]), "#d62728", "$|e_\\phi|$ [rad]",
                 htol)):
            arr = np.maximum(arr, ERROR_FLOOR)
            ax.fill_between(t_all, np.percentile(arr, 10, axis=0),
                            np.percentile(arr, 90, axis=0), color=color, alpha=0.18,
                            linewidth=0)
            ax.semilogy(t_all, np.median(arr, axis=0), color=color, label=f"{lab}: median")
            ax.axhline(tol, color=color, linestyle=":", linewidth=0.8)
        res.forget()
        ax.set_title(f"{styles[v]['label']} ({len(ok)} runs)")
    hide_unused(axes, len(groups), nr, nc)
    if t_all is not None:
        axes[0][0].set_xlim(0.0, min(float(t_all[-1]), max(1.0, 1.25 * t_end)))
        axes[0][0].set_ylim(bottom=ERROR_FLOOR * 0.5)
    for row in axes:
        row[0].set_ylabel("error [m] / [rad]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False,
               bbox_to_anchor=(0.5, 0.04))
    fig.text(0.07, 0.015, "Shaded: 10-90 % of the runs at each time; dotted: the tolerances; "
             "time axis cut 25 % after the last settling time of any run.", fontsize=7)
    footer(fig, res, "error envelopes")
    return fig


def _finite(v: float) -> float:
    return 0.0 if math.isnan(v) else float(v)
