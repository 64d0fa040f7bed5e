"""Findings: short sentences generated from the metrics table, never written by hand.

Each finding states a count or a number read from the rows, so the report
says what the runs show and nothing more.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from qpguide.metrics import TRIVIAL
from qpguide.reporting.style import variant_name
from qpguide.reporting.tables import (
    group_rows,
    nanmedian,
    observed_order,
    scenario_of,
    scenario_title,
    traction_exceeded,
    variant,
)

__all__ = ["findings", "decoupling_findings", "slipping_runs"]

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
        tested = [o for o in order if o != TRIVIAL]
        if not tested:
            continue
        n_first = sum(o == prio for o in tested)
        other = sum(o not in (prio, "unsettled", "tie") for o in tested)
        uns = sum(o == "unsettled" for o in tested)
        s = (f"{variant_name(label, prio)}: the {prio} error settled first in {n_first} of "
             f"{len(tested)} runs that test the order")
        extra = []
        if other:
            low = "e_phi" if prio == "position" else "e_r"
            unit = "rad" if prio == "position" else "m"
            peak, growth = ("peak_e_phi", "growth_e_phi") if prio == "position" \
                else ("peak_e_r", "growth_e_r")
            e0 = [r[peak] - r[growth] for r, o in zip(rs, order, strict=True)
                  if o not in (prio, "unsettled", "tie", TRIVIAL)]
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


def decoupling_findings(rows: Sequence[Row], heading_tol: float, position_tol: float) -> list[str]:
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
            both = [max(r["settle_position"], r["settle_heading"]) for r in vr
                    if r["first"] != "unsettled"]
            if both:
                parts.append((nanmedian(both), variant_name(*v), len(both), len(vr)))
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
    """Runs that slipped (contact physics) or would have (no-slip dynamic plant), per plant."""
    out = []
    plants: dict[str, list[Row]] = {}
    for r in _ok(rows):
        p = r.get("traction_peak", math.nan)
        # inf marks a wheel that lifted off (zero or negative normal load).
        if isinstance(p, float) and not math.isnan(p):
            plants.setdefault(r["plant"], []).append(r)
    for plant, rs in plants.items():
        over = [r for r in rs if traction_exceeded(r)]
        lifted = [r for r in rs if math.isinf(r["traction_peak"])]
        finite = [r for r in rs if math.isfinite(r["traction_peak"])]
        contact = bool(slipping_runs(rs))
        if contact:
            text = (f"{plant} plant: a wheel reached the friction limit (it slipped) in "
                    f"{len(over)} of {len(rs)} runs")
        else:
            text = (f"{plant} plant: the demanded ground force exceeded mu times the normal "
                    f"load (a wheel would slip) in {len(over)} of {len(rs)} runs")
        if lifted:
            text += f", a wheel lifted off in {len(lifted)} of them"
        if finite and not contact:
            lo = min(finite, key=lambda r: r["traction_peak"])
            hi = max(finite, key=lambda r: r["traction_peak"])
            text += (f"; finite traction peaks from {lo['traction_peak']:.2f} "
                     f"({variant_name(*variant(lo))}) to {hi['traction_peak']:.2f} "
                     f"({variant_name(*variant(hi))})")
        out.append(text + ".")
    return out


def slipping_runs(rows: Sequence[Row]) -> list[Row]:
    """Successful runs on a plant where wheels can slip (contact physics)."""
    return [r for r in _ok(rows) if isinstance(r.get("slip_rms"), float)
            and math.isfinite(r["slip_rms"])]


def _contact(rows: Sequence[Row]) -> list[str]:
    """Contact physics: slip per law, what traction-aware limits buy, feedback, agreement."""
    slip = slipping_runs(rows)
    if not slip:
        return []
    out = []
    truth = [r for r in slip if r.get("feedback", "truth") == "truth"]
    for robot, rs in group_rows(truth, lambda r: r["robot"]).items():
        per = {}
        for v, vr in _variants(rs).items():
            per[variant_name(*v)] = (nanmedian([r["slip_rms"] for r in vr]),
                                     max(r["slip_peak"] for r in vr))
        txt = ", ".join(f"{n} {1e3 * m:.1f} (peak {1e3 * pk:.0f})" for n, (m, pk) in
                        sorted(per.items(), key=lambda x: x[1][0]))
        out.append(f"robot {robot}: slip speed of the wheels, root mean square over a run "
                   f"(median over its runs) and largest, in mm/s: {txt}.")
    # Traction-aware variants: a label ending in "_traction" beside the plain one.
    labels = {r["label"] for r in truth}
    pairs = [(lab.removesuffix("_traction"), lab) for lab in sorted(labels)
             if lab.endswith("_traction") and lab.removesuffix("_traction") in labels]
    for base, aware in pairs:
        for prio in ("position", "heading"):
            a = _unique_by(truth, _scenario_key, label=base, priority=prio)
            b = _unique_by(truth, _scenario_key, label=aware, priority=prio)
            keys = sorted(set(a) & set(b))
            if keys:
                out.append(_traction_pair(a, b, keys, base, aware, prio))
    # Early growth of the position error under position priority, per plant.
    grow = group_rows((r for r in _ok(rows) if r["priority"] == "position"
                       and r["initial_kind"] == "named"
                       and r["peak_e_r"] - r["growth_e_r"] > 0.1),  # far from the path
                      lambda r: r["plant"])
    if len(grow) > 1:
        txt = ", ".join(f"{plant} {1e3 * max(r['growth_e_r'] for r in g):.1f} mm"
                        for plant, g in grow.items())
        out.append(f"The paper's robot saw the position error grow during the first seconds "
                   f"even under position priority. Here its largest growth above the initial "
                   f"error (over the laws, from starts far from the path) is: {txt}.")
    # Odometry: how often the order survives, and the final true error.
    for fb in sorted({r.get("feedback", "truth") for r in slip} - {"truth"}):
        rs = [r for r in slip if r.get("feedback") == fb and r["priority"] != "none"
              and observed_order(r) != TRIVIAL]
        if rs:
            kept = sum(r["first"] == r["priority"] for r in rs)
            unsettled = sum(r["first"] == "unsettled" for r in rs)
            final = nanmedian([r["final_e_r"] for r in rs])
            worst = max(r["final_e_r"] for r in rs)
            out.append(f"feedback '{fb}': the high-priority error (true pose) settled first in "
                       f"{kept} of {len(rs)} runs that test the order; in {unsettled} of "
                       f"them the true errors did not both settle; true position error at the "
                       f"end {1e3 * final:.1f} mm (median), {1e3 * worst:.1f} mm (largest).")
    # No-slip plant against contact physics on the same scenario, law and low-level loop,
    # where no wheel slipped on either.
    dyn = _unique_by([r for r in _ok(rows) if r.get("plant_type") == "dynamic"
                      and r.get("feedback", "truth") == "truth"], _plant_pair_key)
    diffs = []
    for r in truth:
        d = dyn.get(_plant_pair_key(r))
        if d is not None and not traction_exceeded(r) and not traction_exceeded(d):
            diffs.append((abs(r["iae_position"] - d["iae_position"]),
                          abs(r["peak_e_r"] - d["peak_e_r"])))
    if diffs:
        out.append(f"Below the traction limit ({len(diffs)} runs where no wheel slipped on "
                   f"either plant) the no-slip dynamic plant and contact physics differ by at "
                   f"most {max(d[0] for d in diffs):.4f} m s in IAE_r and "
                   f"{1e3 * max(d[1] for d in diffs):.2f} mm in the largest position error.")
    return out


def _scenario_key(r: Row) -> tuple[str, ...]:
    """Robot, reference, initial condition and plant of a run."""
    return (r["robot"], r["reference"], r["initial"], r["plant"])


def _plant_pair_key(r: Row) -> tuple[str, ...]:
    """What a dynamic-plant run must share with a contact-physics run to be its twin."""
    return (r["robot"], r["reference"], r["initial"], r["label"], r["priority"],
            r.get("lowlevel", ""))


def _unique_by(rows: Sequence[Row], key: Any, **match: str) -> dict[Any, Row]:
    """The rows matching ``match`` by ``key(row)``, leaving out keys held by several rows.

    A key shared by two runs (say, two dynamic plants that differ only in an
    option) has no single twin, so it is not compared at all.
    """
    groups = group_rows((r for r in rows if all(r[k] == v for k, v in match.items())), key)
    return {k: g[0] for k, g in groups.items() if len(g) == 1}


def _traction_pair(a: dict[Any, Row], b: dict[Any, Row], keys: Sequence[Any], base: str,
                   aware: str, prio: str) -> str:
    """One sentence: a traction-aware variant against its plain law on the same scenarios."""
    ratio = nanmedian([b[k]["slip_rms"] / a[k]["slip_rms"] for k in keys
                       if a[k]["slip_rms"] > 0])
    costs = [b[k][f"settle_{prio}"] - a[k][f"settle_{prio}"] for k in keys]
    settled = [c for c in costs if math.isfinite(c)]
    cost = (f"high-priority settling {nanmedian(settled):+.2f} s (median"
            + ("" if len(settled) == len(keys) else f" over the {len(settled)} where both "
               "settled") + ")") if settled else "the high-priority task never settled under both"
    both = [k for k in keys if observed_order(b[k]) != TRIVIAL]
    kept = sum(b[k]["first"] == prio for k in both)
    return (f"{variant_name(aware, prio)} against {variant_name(base, prio)} on the same "
            f"{len(keys)} scenarios: slip rms x {ratio:.2f} (median), {cost}; the {prio} "
            f"error settled first in {kept} of the {len(both)} that test the order.")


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
        ("Decoupling of translation and rotation", decoupling_findings(rows, heading_tol,
                                                               position_tol)),
        ("Settling", _fastest(rows) + _random_settling(rows)),
        ("Infeasible references", _feasibility(feasibility, rows)),
        ("Traction", _traction(rows)),
        ("Contact physics: slip, traction-aware limits, feedback", _contact(rows)),
        ("Solvers and failures", _solver(rows)),
    ]
    return [(h, s) for h, s in sections if s]

