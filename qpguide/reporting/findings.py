"""Sentences generated from the metrics table, each stating a count or a number read from
the rows: the Findings section (:func:`findings`) and the summary page's headline scenario,
experiment and findings in numbers."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from qpguide.metrics import TRIVIAL
from qpguide.reporting.style import variant_name
from qpguide.reporting.sweeps import GROWTH_SEEN
from qpguide.reporting.tables import (
    BOUND_SLACK,
    Row,
    group_rows,
    nanmedian,
    observed_order,
    scenario_of,
    scenario_title,
    successful,
    traction_exceeded,
    variant,
)
from qpguide.roles import EXACT_SCALING, IDEAL_PLANT, OPTIMAL_REFERENCES, PAPER_LAW

__all__ = ["findings", "decoupling_findings", "slipping_runs", "slip_growth", "study_answers",
           "traction_runs", "HeadlineLine", "Headline", "headline", "experiment_sentences",
           "summary_findings"]


def _order(rows: Sequence[Row]) -> list[str]:
    out = []
    for (label, prio), rs in group_rows(successful(rows), variant).items():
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
            low, unit, peak, growth = (("e_phi", "rad", "peak_e_phi", "growth_e_phi")
                                       if prio == "position"
                                       else ("e_r", "m", "peak_e_r", "growth_e_r"))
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
    for (label, prio), rs in group_rows(successful(rows), variant).items():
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
    return group_rows((r for r in successful(rows) if r["initial_kind"] == initial_kind),
                      scenario_of)


def _names(rows: Sequence[Row], peak: str, unit: str) -> str:
    return ", ".join(f"{variant_name(*variant(r))} {r[peak]:.3g} {unit}"
                     for r in sorted(rows, key=lambda r: -r[peak]))


def decoupling_findings(rows: Sequence[Row], heading_tol: float, position_tol: float) -> list[str]:
    """Decoupling of translation and rotation, per scenario of a named start.

    Where a start disturbs one task only (its error starts outside its tolerance), the
    two were *not decoupled* under a law for which the other error is not the
    high-priority task and its largest value (``peak_e_*``) exceeds its tolerance. A
    start that disturbs no task tests no coupling: an excursion there is a lag.
    """
    out = []
    tasks = (("heading", "peak_e_phi", "growth_e_phi", heading_tol, "rad", "e_phi"),
             ("position", "peak_e_r", "growth_e_r", position_tol, "m", "e_r"))
    for key, rs in _by_scenario(rows, "named").items():
        disturbed = {task: not all(r[peak] - r[growth] <= tol for r in rs)
                     for task, peak, growth, tol, _, _ in tasks}
        if not any(disturbed.values()):
            left = [(name, tol, unit, [r for r in rs if r[peak] > tol], peak)
                    for _, peak, _, tol, unit, name in tasks]
            s = (f"{scenario_title(key)}: both errors start within their tolerances, so the "
                 "start disturbs no task and tests no coupling")
            lags = [f"{name} left its {tol:g} {unit} tolerance under {_names(over, peak, unit)}"
                    for name, tol, unit, over, peak in left if over]
            if lags:
                s += ("; still, " + "; ".join(lags) + " (a lag after the start, with no task "
                      "to decouple from)")
            out.append(s + ".")
            continue
        for task, peak, _growth, tol, unit, name in tasks:
            other = "position" if task == "heading" else "heading"
            if disturbed[task] or not disturbed[other]:
                continue
            over = [r for r in rs if r[peak] > tol]
            low = [r for r in over if r["priority"] != task]
            rest = [r for r in over if r["priority"] == task]
            if not over:
                out.append(f"{scenario_title(key)}: only the {other} was disturbed, and no law "
                           f"let {name} leave its {tol:g} {unit} tolerance (translation and "
                           "rotation stayed decoupled).")
                continue
            parts = []
            if low:
                parts.append(f"{name}, not the high-priority task of these laws, exceeded its "
                             f"{tol:g} {unit} tolerance (largest value) under "
                             f"{_names(low, peak, unit)}: translation and rotation were not "
                             "decoupled")
            if rest:
                parts.append(f"under {task} priority, where it is the high-priority task, "
                             f"{name} left its {tol:g} {unit} tolerance too: "
                             f"{_names(rest, peak, unit)}")
            held = [variant_name(*variant(r)) for r in rs if r[peak] <= tol]
            if held:
                parts.append(f"it stayed within its tolerance under {', '.join(held)}")
            out.append(f"{scenario_title(key)}: only the {other} was disturbed; "
                       + "; ".join(parts) + ".")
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
        for v, vr in group_rows(rs, variant).items():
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
        rs = [r for r in successful(rows) if r["robot"] == f["robot"]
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
    for plant, rs in group_rows(traction_runs(rows), lambda r: r["plant"]).items():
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


def traction_runs(rows: Sequence[Row]) -> list[Row]:
    """Successful runs with a traction peak (``inf``: a wheel lifted off, zero or negative
    normal load)."""
    return [r for r in successful(rows) if isinstance(r.get("traction_peak"), float)
            and not math.isnan(r["traction_peak"])]


def slipping_runs(rows: Sequence[Row]) -> list[Row]:
    """Successful runs on a plant where wheels can slip (contact physics)."""
    return [r for r in successful(rows) if isinstance(r.get("slip_rms"), float)
            and math.isfinite(r["slip_rms"])]


def _truth(rows: Sequence[Row]) -> list[Row]:
    """Runs on contact physics fed back the true pose."""
    return [r for r in slipping_runs(rows) if r.get("feedback", "truth") == "truth"]


def _slip_per_robot(rows: Sequence[Row]) -> list[str]:
    out = []
    for robot, rs in group_rows(_truth(rows), lambda r: r["robot"]).items():
        per = {}
        for v, vr in group_rows(rs, variant).items():
            per[variant_name(*v)] = (nanmedian([r["slip_rms"] for r in vr]),
                                     max(r["slip_peak"] for r in vr))
        txt = ", ".join(f"{n} {1e3 * m:.1f} (peak {1e3 * pk:.0f})" for n, (m, pk) in
                        sorted(per.items(), key=lambda x: x[1][0]))
        out.append(f"robot {robot}: slip speed of the wheels, root mean square over a run "
                   f"(median over its runs) and largest, in mm/s: {txt}.")
    return out


def _traction_aware(rows: Sequence[Row]) -> list[str]:
    """Traction-aware variants (a label ending in "_traction") against the plain law."""
    truth = _truth(rows)
    out = []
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
    return out


FAR_FROM_PATH = 0.1
"""Initial position error [m] of a start "far from the path" (the paper's start: 1.4 m)."""


def _signed(v: float) -> str:
    """``v`` to 0.1 with its sign, ``+0.0`` for what rounds to zero (never ``-0.0``)."""
    return f"{round(float(v), 1) + 0.0:+.1f}"


def slip_growth(rows: Sequence[Row]) -> list[str]:
    """Does wheel slip explain the early growth of the position error? Twin runs under
    position priority from starts farther than :data:`FAR_FROM_PATH` from the path:
    contact physics (true pose) against the no-slip dynamic plant, growths from
    :data:`~qpguide.reporting.sweeps.GROWTH_SEEN`."""
    dyn = _dynamic_twins(rows)
    pairs = [(r, dyn[_plant_pair_key(r)]) for r in _truth(rows)
             if r["priority"] == "position" and r["initial_kind"] == "named"
             and r["peak_e_r"] - r["growth_e_r"] > FAR_FROM_PATH
             and _plant_pair_key(r) in dyn]
    if not pairs:
        return []
    seen = GROWTH_SEEN
    only_slip = sum(c["growth_e_r"] >= seen > d["growth_e_r"] for c, d in pairs)
    both = sum(c["growth_e_r"] >= seen and d["growth_e_r"] >= seen for c, d in pairs)
    only_dry = sum(d["growth_e_r"] >= seen > c["growth_e_r"] for c, d in pairs)
    diff = [1e3 * (c["growth_e_r"] - d["growth_e_r"]) for c, d in pairs]
    if only_slip == 0 and both == 0 and only_dry == 0:
        verdict = (f"neither plant grows it by {100 * seen:g} cm: these runs do not reproduce "
                   "the paper's early growth, with or without slip")
    elif only_slip == 0:
        verdict = ("every run that grows it with slip grows it without slip too, so slip "
                   "does not explain it")
    elif both == 0 and only_dry == 0:
        verdict = "it grows only where the wheels slip, so slip explains it in these runs"
    else:
        verdict = (f"slip alone explains it in {only_slip} of the {len(pairs)} runs; in "
                   f"{both + only_dry} it grows by {100 * seen:g} cm without slip")
    out = [f"Does wheel slip explain the paper's early error growth? Under position priority, "
           f"from the starts far from the path ({len(pairs)} twin runs: contact physics with the "
           f"true pose against the no-slip dynamic plant, same robot, start, law and wheel "
           f"loop), e_r grows by at least {100 * seen:g} cm above its start in "
           f"{only_slip + both} runs with slip and {both + only_dry} without; slip changes "
           f"the growth by {_signed(nanmedian(diff))} mm (median; {_signed(min(diff))} to "
           f"{_signed(max(diff))} mm): {verdict}."]
    parts = []
    by_robot: dict[str, list[tuple[Row, Row]]] = {}
    for c, d in pairs:
        by_robot.setdefault(c["robot"], []).append((c, d))
    for robot, ps in by_robot.items():
        parts.append(f"{robot} {1e3 * nanmedian([c['growth_e_r'] for c, _ in ps]):.1f} mm with "
                     f"slip (slip rms {1e3 * nanmedian([c['slip_rms'] for c, _ in ps]):.1f} "
                     f"mm/s), {1e3 * nanmedian([d['growth_e_r'] for _, d in ps]):.1f} mm "
                     "without")
    if len(parts) > 1:
        out.append("Median growth of e_r in those runs, per robot: " + "; ".join(parts) + ".")
    return out


def _feedback(rows: Sequence[Row]) -> list[str]:
    """Per pose feedback on contact physics: the order and the final true error."""
    slip = slipping_runs(rows)
    out = []
    feedbacks = sorted({r.get("feedback", "truth") for r in slip},
                       key=lambda f: (f != "truth", f))
    for fb in feedbacks if len(feedbacks) > 1 else []:
        rs = [r for r in slip if r.get("feedback", "truth") == fb and r["priority"] != "none"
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
    return out


def _plant_agreement(rows: Sequence[Row]) -> list[str]:
    """No-slip plant against contact physics on the same scenario, law and low-level loop,
    where no wheel slipped on either."""
    dyn = _dynamic_twins(rows)
    diffs = []
    for r in _truth(rows):
        d = dyn.get(_plant_pair_key(r))
        if d is not None and not traction_exceeded(r) and not traction_exceeded(d):
            diffs.append((abs(r["iae_position"] - d["iae_position"]),
                          abs(r["peak_e_r"] - d["peak_e_r"])))
    if not diffs:
        return []
    return [f"Below the traction limit ({len(diffs)} runs where no wheel slipped on "
            f"either plant) the no-slip dynamic plant and contact physics differ by at "
            f"most {max(d[0] for d in diffs):.4f} m s in IAE_r and "
            f"{1e3 * max(d[1] for d in diffs):.2f} mm in the largest position error."]


def _contact(rows: Sequence[Row]) -> list[str]:
    """Contact physics: slip per law, the early growth, traction-aware limits, feedback,
    agreement with the no-slip plant."""
    return (_slip_per_robot(rows) + slip_growth(rows) + _traction_aware(rows)
            + _feedback(rows) + _plant_agreement(rows))


def study_answers(rows: Sequence[Row]) -> list[str]:
    """What a contact-physics study asks (slip and the early growth, pose feedback,
    traction-aware limits, agreement with the no-slip plant), answered in numbers."""
    if not slipping_runs(rows):
        return []
    return slip_growth(rows) + _feedback(rows) + _traction_aware(rows) + _plant_agreement(rows)


def _scenario_key(r: Row) -> tuple[str, ...]:
    """Robot, reference, initial condition and plant of a run."""
    return (r["robot"], r["reference"], r["initial"], r["plant"])


def _plant_pair_key(r: Row) -> tuple[str, ...]:
    """What a dynamic-plant run must share with a contact-physics run to be its twin."""
    return (r["robot"], r["reference"], r["initial"], r["label"], r["priority"],
            r.get("lowlevel", ""))


def _dynamic_twins(rows: Sequence[Row]) -> dict[Any, Row]:
    """The no-slip dynamic-plant runs fed back the true pose, by :func:`_plant_pair_key`."""
    return _unique_by([r for r in successful(rows) if r.get("plant_type") == "dynamic"
                       and r.get("feedback", "truth") == "truth"], _plant_pair_key)


def _unique_by(rows: Sequence[Row], key: Any, **match: str) -> dict[Any, Row]:
    """The rows matching ``match`` by ``key(row)``, leaving out keys held by several rows
    (two dynamic plants that differ only in an option: no single twin to compare)."""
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
    ok = successful(rows)
    failed = [r for r in rows if r["status"] != "ok"]
    out = []
    fb = [(variant_name(*v), sum(int(r["fallbacks"]) for r in rs),
           sum(int(r["fallbacks"]) > 0 for r in rs), len(rs))
          for v, rs in group_rows(ok, variant).items()]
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


# ------------------------------------------------------------------ the summary page

@dataclass(frozen=True)
class HeadlineLine:
    """One law and priority on the headline scenario (medians over runs for random starts)."""

    label: str
    controller: str
    priority: str
    settle_position: float
    settle_heading: float
    bound_use: float
    """Mean over saturated steps of the largest wheel load ``max_j |qdot_j| / qdot_max_j``
    (``nan``: the law never limited the command)."""

    @property
    def name(self) -> str:
        return variant_name(self.label, self.priority)


@dataclass(frozen=True)
class Headline:
    """The scenario of the summary figure and its lines."""

    key: tuple[str, str, str, str]
    lines: list[HeadlineLine]

    @property
    def random(self) -> bool:
        """Random initial conditions: the lines hold medians over their runs."""
        return self.key[2] == "random"

    @property
    def title(self) -> str:
        return scenario_title(self.key) + (" (medians over the runs)" if self.random else "")


def _is_kinematic(r: Row) -> bool:
    return str(r.get("plant_type", r["plant"])) == IDEAL_PLANT


def _headline_rows(rows: Sequence[Row]) -> tuple[tuple[str, str, str, str], list[Row]] | None:
    ok = successful(rows)
    if not ok:
        return None
    kin = [r for r in ok if _is_kinematic(r)] or ok
    scenarios = group_rows(kin, scenario_of)
    for key, rs in scenarios.items():  # first named start that disturbs both tasks
        if key[2] != "random" and sum(observed_order(r) != TRIVIAL for r in rs) * 2 > len(rs):
            return key, rs
    for key, rs in scenarios.items():
        if key[2] == "random":
            return key, rs
    key = next(iter(scenarios))
    return key, scenarios[key]


def headline(rows: Sequence[Row]) -> Headline | None:
    """The summary figure's scenario (on the kinematic plant if any ran: the first named
    start that disturbs both tasks, else the random starts) and one line per law and
    priority; ``None`` if no run succeeded."""
    found = _headline_rows(rows)
    if found is None:
        return None
    key, rs = found
    lines = []
    for (label, prio), vr in group_rows(rs, variant).items():
        lines.append(HeadlineLine(
            label, str(vr[0]["controller"]), prio,
            nanmedian(r["settle_position"] for r in vr),
            nanmedian(r["settle_heading"] for r in vr),
            nanmedian(r["bound_use_saturated"] for r in vr)))
    return Headline(key, lines)


def _join(items: Sequence[str]) -> str:
    if len(items) <= 2:
        return " and ".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def experiment_sentences(rows: Sequence[Row], study: dict[str, Any],
                         tolerances: tuple[float, float]) -> list[str]:
    """What was run, in three sentences, from the rows and the study file."""
    ok = successful(rows)
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    refs = list(dict.fromkeys(r["reference"] for r in rows))
    named = list(dict.fromkeys(r["initial"] for r in rows if r["initial_kind"] == "named"))
    n_random = len({r["initial"] for r in rows if r["initial_kind"] == "random"})
    starts = [f"'{n}'" for n in named] + ([f"{n_random} random start poses"] if n_random else [])
    plants = list(dict.fromkeys(r["plant"] for r in rows))
    laws = list(dict.fromkeys(r["label"] for r in rows))
    prio_laws = list(dict.fromkeys(r["label"] for r in rows if r["priority"] != "none"))
    ptol, htol = tolerances
    s1 = (f"{len(rows)} runs ({len(ok)} succeeded) of {len(laws)} guidance laws "
          f"({_join(laws)}) steer the robot{'s' if len(robots) > 1 else ''} {_join(robots)} "
          f"onto the reference{'s' if len(refs) > 1 else ''} {_join(refs)} from "
          f"{_join(starts)}, on the {_join(plants)} plant{'s' if len(plants) > 1 else ''}.")
    s2 = (f"Every law must keep each wheel within its speed limit; the task-priority laws "
          f"({_join(prio_laws)}) run once with the position and once with the heading as the "
          f"high-priority task." if prio_laws else
          "Every law must keep each wheel within its speed limit.")
    s3 = (f"A task has settled when its error stays below {ptol:g} m (position) or "
          f"{htol:g} rad (heading) until the end of the {study.get('duration')} s run; "
          f"the guidance period is {study.get('dt', 0.01)} s.")
    storage = study.get("storage", {})
    series = storage.get("series", "full") if isinstance(storage, dict) else "full"
    if series == "none":
        s3 += (" The runs kept their metrics only ([storage] series = \"none\"), so this "
               "report has no time-series pages.")
    elif series == "decimated":
        s3 += (" The runs kept their time series at 301 instants at most ([storage] series = "
               "\"decimated\"); the metrics come from the full runs.")
    return [s1, s2, s3]


# ------------------------------------------------------------------ findings in numbers

def _order_numbers(rows: Sequence[Row]) -> list[str]:
    """Which task settled first, per law, counted over every run that tests the order."""
    out = []
    by_prio = group_rows(successful(rows), lambda r: r["priority"])
    for prio in ("position", "heading"):
        parts = []
        for (label, _), rs in group_rows(by_prio.get(prio, []), variant).items():
            tested = [r for r in rs if observed_order(r) != TRIVIAL]
            if tested:
                parts.append(f"{label} {sum(r['first'] == prio for r in tested)} of "
                             f"{len(tested)}")
        if parts:
            out.append(f"{prio.capitalize()} priority: the {prio} error settled first in "
                       f"{'; '.join(parts)} runs that test the order.")
    parts = []
    for (label, _), rs in group_rows(by_prio.get("none", []), variant).items():
        orders = [observed_order(r) for r in rs if observed_order(r) != TRIVIAL]
        if orders:
            counts = {k: orders.count(k) for k in ("position", "heading")}
            parts.append(f"{label} position {counts['position']}, heading {counts['heading']}")
    if parts:
        out.append(f"Laws without priorities (which task settled first, of the runs that "
                   f"test the order): {'; '.join(parts)}.")
    return out


def _pct_longer(a: float, b: float) -> str:
    """How much longer ``sigma`` (``a``) takes than a law settling at ``b``."""
    if not (b > 0 and math.isfinite(a) and math.isfinite(b)):
        return "not comparable: one never settled"
    pct = 100.0 * (a / b - 1.0)
    if abs(pct) < 0.5:
        return "the same"
    return f"sigma {pct:.0f} % longer" if pct > 0 else f"sigma {-pct:.0f} % shorter"


def _span(lo: float, hi: float) -> str:
    """``"between 0.12 s sooner and 0.05 s later"`` for differences ``lo <= hi`` [s]."""
    def one(v: float) -> str:
        return f"{abs(v):.2f} s {'sooner' if v < 0 else 'later'}"
    return one(lo) if lo == hi else f"between {one(lo)} and {one(hi)}"


def _conservatism(h: Headline) -> list[str]:
    """``sigma`` against ``exact`` and the optimal references on the headline scenario."""
    by = {(ln.controller, ln.label, ln.priority): ln for ln in h.lines}
    out = []
    for prio in ("position", "heading"):
        sigma = next((ln for (c, _, p), ln in by.items() if c == PAPER_LAW and p == prio), None)
        if sigma is None:
            continue
        attr = f"settle_{prio}"
        low = "heading" if prio == "position" else "position"
        ts = getattr(sigma, attr)
        others = [ln for (c, _, p), ln in by.items() if p == prio and c != PAPER_LAW
                  and c in (EXACT_SCALING, *OPTIMAL_REFERENCES)]
        if not others:
            continue
        parts = [f"{ln.label} {getattr(ln, attr):.2f} s ({_pct_longer(ts, getattr(ln, attr))})"
                 for ln in others]
        low_parts = [f"{ln.label} {getattr(ln, f'settle_{low}'):.2f} s" for ln in others]
        out.append(f"{prio.capitalize()} priority, {'median ' if h.random else ''}settling of "
                   f"the high-priority {prio}: sigma {ts:.2f} s against {_join(parts)}; of the "
                   f"{low}: sigma {getattr(sigma, f'settle_{low}'):.2f} s against "
                   f"{_join(low_parts)}.")
    uses = [ln for ln in h.lines if math.isfinite(ln.bound_use)
            and ln.controller in (PAPER_LAW, EXACT_SCALING, *OPTIMAL_REFERENCES)]
    if uses:
        out.append("Fraction of the wheel bound used on the steps where the law limited the "
                   "command (mean of the largest wheel load): "
                   + _join([f"{ln.name} {ln.bound_use:.2f}" for ln in uses]) + ".")
    return out


def _twin_key(r: Row) -> tuple[Any, ...]:
    return (r["robot"], r["reference"], r["initial"], r["label"], r["priority"])


def _plant_changes(rows: Sequence[Row]) -> list[str]:
    """What each motor-driven plant changes against the kinematic plant, on twin runs."""
    ok = successful(rows)
    kin = {_twin_key(r): r for r in ok if _is_kinematic(r)
           and r.get("feedback", "truth") == "truth"}
    out = []
    for plant, rs in group_rows([r for r in ok if not _is_kinematic(r)],
                                lambda r: r["plant"]).items():
        pairs = [(r, kin[_twin_key(r)]) for r in rs if _twin_key(r) in kin]
        prio_pairs = [(r, k) for r, k in pairs if r["priority"] != "none"]
        parts = []
        if prio_pairs:
            d = [r[f"settle_{r['priority']}"] - k[f"settle_{r['priority']}"]
                 for r, k in prio_pairs]
            fin = [x for x in d if math.isfinite(x)]
            if fin:
                parts.append(f"the high-priority task settles {_span(min(fin), max(fin))} "
                             f"than on the kinematic plant (median {nanmedian(fin):+.2f} s over "
                             f"{len(fin)} twin runs)")
            pos = [(r, k) for r, k in prio_pairs if r["priority"] == "position"]
            if pos:
                grow = max(r["growth_e_r"] for r, _ in pos)
                kin_grow = max(k["growth_e_r"] for _, k in pos)
                parts.append(f"under position priority the position error grows by up to "
                             f"{1e3 * grow:.1f} mm above its start (kinematic plant "
                             f"{1e3 * kin_grow:.1f} mm)")
        # without twins, every task-priority run of the plant
        prio_runs = ([r for r, _ in prio_pairs] if pairs
                     else [r for r in rs if r["priority"] != "none"])
        tested = [r for r in prio_runs if observed_order(r) != TRIVIAL]
        if tested:
            parts.append(f"the high-priority task settles first in "
                         f"{sum(r['first'] == r['priority'] for r in tested)} of "
                         f"{len(tested)} runs that test the order")
        traction = traction_runs(rs)
        if traction:
            n_over = sum(traction_exceeded(r) for r in traction)
            contact = bool(slipping_runs(traction))
            parts.append(f"a wheel slipped in {n_over} of {len(traction)} runs" if contact else
                         f"the demanded ground force exceeded mu times the normal load (a wheel "
                         f"would slip) in {n_over} of {len(traction)} runs")
            if contact:
                parts.append("slip speed rms median "
                             f"{1e3 * nanmedian(r['slip_rms'] for r in traction):.1f} mm/s")
        if parts:
            out.append(f"{plant} plant: " + "; ".join(parts) + ".")
    return out


def _across_robots(rows: Sequence[Row]) -> list[str]:
    """Per robot (several robots only): sigma against exact on that robot's headline scenario."""
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    if len(robots) < 2:
        return []
    out = []
    for robot in robots:
        h = headline([r for r in rows if r["robot"] == robot])
        if h is None:
            continue
        by = {(ln.controller, ln.priority): ln for ln in h.lines}
        parts = []
        for prio in ("position", "heading"):
            sigma, exact = by.get((PAPER_LAW, prio)), by.get((EXACT_SCALING, prio))
            if sigma is None or exact is None:
                continue
            a, b = getattr(sigma, f"settle_{prio}"), getattr(exact, f"settle_{prio}")
            parts.append(f"{prio} priority: high-priority settling sigma {a:.2f} s, exact "
                         f"{b:.2f} s ({_pct_longer(a, b)}); bound used {sigma.bound_use:.2f} "
                         f"against {exact.bound_use:.2f}")
        if parts:
            out.append(f"{robot} ({h.title.split(', ', 1)[1]}): " + "; ".join(parts) + ".")
    return out


def summary_findings(rows: Sequence[Row], position_tol: float, heading_tol: float
                     ) -> list[tuple[str, list[str]]]:
    """Findings in numbers for the summary page: ``(heading, sentences)``, empty ones left out."""
    h = headline(rows)
    # The decoupling test on the headline robot, reference and plant (all of them: Findings).
    same = ([r for r in rows if scenario_of(r)[:2] == h.key[:2]
             and r["plant"] == h.key[3]] if h else [])
    sections = [
        ("Wheel slip: contact physics against the no-slip plant", study_answers(rows)),
        ("Which task settles first (every scenario; runs that test the order)",
         _order_numbers(rows)),
        (f"Decoupling ({h.key[3]} plant)" if h else "Decoupling",
         decoupling_findings(same, heading_tol, position_tol)),
        ("How conservative is sigma? (the scenario of the figure)",
         _conservatism(h) if h else []),
        ("Sigma against exact on every robot", _across_robots(rows)),
        ("What the motor-driven plants change", _plant_changes(rows)),
    ]
    return [(t, s) for t, s in sections if s]
