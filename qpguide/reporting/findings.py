"""Findings: short sentences generated from the metrics table, never written by hand.

Each finding states a count or a number read from the rows, so the report
says what the runs show and nothing more.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from qpguide.reporting.style import variant_name
from qpguide.reporting.tables import observed_order, scenario_of, scenario_title, variant

__all__ = ["findings"]

Row = dict[str, Any]

BOUND_SLACK = 1e-9
"""``max |qdot|/qmax`` above ``1 + BOUND_SLACK`` counts as a violated wheel limit."""


def _ok(rows: Sequence[Row]) -> list[Row]:
    return [r for r in rows if r["status"] == "ok"]


def _variants(rows: Sequence[Row]) -> dict[tuple[str, str], list[Row]]:
    out: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        out.setdefault(variant(r), []).append(r)
    return out


def _order(rows: Sequence[Row]) -> list[str]:
    out = []
    for (label, prio), rs in _variants(_ok(rows)).items():
        if prio == "none":
            continue
        order = [observed_order(r) for r in rs]
        tested = [o for o in order if o != "undisturbed"]
        if not tested:
            continue
        n_first = sum(o == prio for o in tested)
        other = sum(o not in (prio, "unsettled", "tie") for o in tested)
        uns = sum(o == "unsettled" for o in tested)
        s = (f"{variant_name(label, prio)}: the {prio} error settled first in {n_first} of "
             f"{len(tested)} runs that disturbed both tasks")
        extra = []
        if other:
            low = "e_phi" if prio == "position" else "e_r"
            unit = "rad" if prio == "position" else "m"
            peak, growth = ("peak_e_phi", "growth_e_phi") if prio == "position" \
                else ("peak_e_r", "growth_e_r")
            e0 = [r[peak] - r[growth] for r, o in zip(rs, order, strict=True)
                  if o not in (prio, "unsettled", "tie", "undisturbed")]
            span = (f"= {e0[0]:.3g} {unit}" if len(e0) == 1
                    else f"between {min(e0):.3g} and {max(e0):.3g} {unit}")
            extra.append(f"the other task first in {other}, which started with {low}(0) "
                         f"{span}")
        if uns:
            extra.append(f"not both settled in {uns}")
        if extra:
            s += " (" + "; ".join(extra) + ")"
        out.append(s + ".")
    return out


def _bounds(rows: Sequence[Row]) -> list[str]:
    out = []
    kept = []
    for (label, prio), rs in _variants(_ok(rows)).items():
        worst = max(r["max_bound_ratio"] for r in rs)
        n_bad = sum(r["max_bound_ratio"] > 1.0 + BOUND_SLACK for r in rs)
        if n_bad:
            out.append(f"{variant_name(label, prio)} exceeded the wheel-speed limit in {n_bad} "
                       f"of {len(rs)} runs (max |qdot|/qdot_max = {worst:.3f}).")
        else:
            kept.append((variant_name(label, prio), worst))
    if kept:
        names = ", ".join(n for n, _ in kept)
        worst = max(w for _, w in kept)
        out.append(f"{names}: |qdot| <= qdot_max at every step of every run "
                   f"(largest ratio {worst:.3f}).")
    return out


def _by_scenario(rows: Sequence[Row], initial_kind: str
                 ) -> dict[tuple[str, str, str, str], list[Row]]:
    """Successful runs with ``initial_kind`` ("named" or "random"), grouped by scenario."""
    out: dict[tuple[str, str, str, str], list[Row]] = {}
    for r in _ok(rows):
        if r["initial_kind"] == initial_kind:
            out.setdefault(scenario_of(r), []).append(r)
    return out


def _decoupling(rows: Sequence[Row], heading_tol: float, position_tol: float) -> list[str]:
    """Growth of an error that started within its tolerance: the sign of lost decoupling."""
    out = []
    for key, rs in _by_scenario(rows, "named").items():
        for err, peak, growth, tol, unit, name in (
                ("heading", "peak_e_phi", "growth_e_phi", heading_tol, "rad", "e_phi"),
                ("position", "peak_e_r", "growth_e_r", position_tol, "m", "e_r")):
            starts = [r[peak] - r[growth] for r in rs]
            if not all(s <= tol for s in starts):
                continue
            grew = [(variant_name(*variant(r)), r[growth]) for r in rs if r[growth] > tol]
            held = [variant_name(*variant(r)) for r in rs if r[growth] <= tol]
            if not grew:
                other = "position" if err == "heading" else "heading"
                out.append(f"{scenario_title(key)}: only the {other} was disturbed, and no "
                           f"law let {name} leave its tolerance.")
                continue
            worst = ", ".join(f"{n} by {g:.3g} {unit}" for n, g in
                              sorted(grew, key=lambda x: -x[1]))
            s = (f"{scenario_title(key)}: {name} started within its tolerance and grew under "
                 f"{worst}")
            if held:
                s += f"; it stayed within {tol:g} {unit} under {', '.join(held)}"
            out.append(s + " (growth of an undisturbed error: translation and rotation "
                       "were not decoupled).")
    return out


def _fastest(rows: Sequence[Row]) -> list[str]:
    out = []
    for key, rs in _by_scenario(rows, "named").items():
        cands = [(max(r["settle_position"], r["settle_heading"]), variant_name(*variant(r)))
                 for r in rs if r["first"] != "unsettled"
                 and r["max_bound_ratio"] <= 1.0 + BOUND_SLACK]
        if cands:
            t, name = min(cands)
            out.append(f"{scenario_title(key)}: both errors settled soonest under {name} "
                       f"({t:.2f} s) among the laws that respect the wheel limit.")
    return out


def _random_settling(rows: Sequence[Row]) -> list[str]:
    """Median time to settle both errors over the random initial conditions, per law."""
    out = []
    for key, rs in _by_scenario(rows, "random").items():
        parts = []
        for v, vr in _variants(rs).items():
            both = sorted(max(r["settle_position"], r["settle_heading"]) for r in vr
                          if r["first"] != "unsettled")
            if both:
                parts.append((both[len(both) // 2] if len(both) % 2 else
                              0.5 * (both[len(both) // 2 - 1] + both[len(both) // 2]),
                              variant_name(*v), len(both), len(vr)))
        if parts:
            txt = ", ".join(f"{name} {m:.2f} s" + ("" if n == k else f" ({n} of {k} settled)")
                            for m, name, n, k in sorted(parts))
            out.append(f"{scenario_title(key)}: median time until both errors settled: "
                       f"{txt}.")
    return out


def _feasibility(feas: Sequence[dict[str, Any]], rows: Sequence[Row]) -> list[str]:
    out = []
    for f in feas:
        if f["feasible"]:
            continue
        rs = [r for r in _ok(rows) if r["robot"] == f["robot"]
              and r["reference"] == f["reference"]
              and r["max_bound_ratio"] <= 1.0 + BOUND_SLACK]
        settled = sum(r["first"] != "unsettled" for r in rs)
        prio = [r for r in rs if r["priority"] != "none"]
        high = sum(not math.isnan(r[f"settle_{r['priority']}"]) for r in prio)
        s = (f"robot {f['robot']}, reference '{f['reference']}' violates eqs. (36)-(37) "
             f"(position load {f['position_load']:.2f}, heading load {f['heading_load']:.2f}; "
             f"both must stay below 0.5). Among the laws that respect the wheel limit, both "
             f"errors settled in {settled} of {len(rs)} runs")
        if prio:
            s += (f"; the high-priority error settled in {high} of {len(prio)} runs of the "
                  "task-priority laws")
        out.append(s + ".")
    return out


def _traction(rows: Sequence[Row]) -> list[str]:
    """Dynamic plant: runs whose demanded ground force exceeded the friction limit."""
    out = []
    plants: dict[str, list[tuple[float, str]]] = {}
    for (label, prio, plant), rs in _by_plant(_ok(rows)).items():
        for r in rs:
            p = r.get("traction_peak", math.nan)
            # inf marks a wheel that lifted off (zero or negative normal load).
            if isinstance(p, float) and not math.isnan(p):
                plants.setdefault(plant, []).append((p, variant_name(label, prio)))
    for plant, peaks in plants.items():
        slip = [x for x in peaks if x[0] > 1.0]
        lifted = [x for x in peaks if math.isinf(x[0])]
        finite = [x for x in peaks if math.isfinite(x[0])]
        text = (f"{plant} plant: the demanded ground force exceeded mu times the normal "
                f"load (a wheel would slip) in {len(slip)} of {len(peaks)} runs")
        if lifted:
            text += f", a wheel lifted off in {len(lifted)} of them"
        if finite:
            lo, hi = min(finite), max(finite)
            text += f"; finite traction peaks from {lo[0]:.2f} ({lo[1]}) to {hi[0]:.2f} ({hi[1]})"
        out.append(text + ".")
    return out


def _by_plant(rows: Sequence[Row]) -> dict[tuple[str, str, str], list[Row]]:
    out: dict[tuple[str, str, str], list[Row]] = {}
    for r in rows:
        out.setdefault((*variant(r), r["plant"]), []).append(r)
    return out


def _solver(rows: Sequence[Row]) -> list[str]:
    ok = _ok(rows)
    failed = [r for r in rows if r["status"] != "ok"]
    out = []
    fb = [(variant_name(*v), sum(int(r["fallbacks"]) for r in rs),
           sum(int(r["fallbacks"]) > 0 for r in rs), len(rs))
          for v, rs in _variants(ok).items()]
    with_fb = [x for x in fb if x[1] > 0]
    if with_fb:
        for name, total, n_runs, n in with_fb:
            out.append(f"{name}: {total} solver fallbacks in {n_runs} of {n} runs.")
    else:
        out.append(f"No solver fallbacks in {len(ok)} runs.")
    if failed:
        out.append(f"{len(failed)} runs failed (see the table of failed runs).")
    return out


def findings(rows: Sequence[Row], feasibility: Sequence[dict[str, Any]],
             position_tol: float, heading_tol: float) -> list[tuple[str, list[str]]]:
    """Sections of findings: ``(heading, sentences)``; empty sections are left out."""
    sections = [
        ("Convergence order", _order(rows)),
        ("Wheel-speed limit", _bounds(rows)),
        ("Decoupling of translation and rotation", _decoupling(rows, heading_tol,
                                                               position_tol)),
        ("Settling", _fastest(rows) + _random_settling(rows)),
        ("Infeasible references", _feasibility(feasibility, rows)),
        ("Traction (dynamic plant)", _traction(rows)),
        ("Solvers and failures", _solver(rows)),
    ]
    return [(h, s) for h, s in sections if s]

