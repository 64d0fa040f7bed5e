"""The report's summary, read from the rows of ``metrics.csv`` alone: the headline
scenario a reader looks at first (:func:`headline`), what was run
(:func:`experiment_sentences`) and the findings in numbers (:func:`summary_findings`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from qpguide.metrics import TRIVIAL
from qpguide.reporting.findings import (
    decoupling_findings,
    slipping_runs,
    study_answers,
    traction_runs,
)
from qpguide.reporting.style import variant_name
from qpguide.reporting.tables import (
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

__all__ = ["HeadlineLine", "Headline", "headline", "experiment_sentences", "summary_findings"]

Row = dict[str, Any]

SIGMA, EXACT = PAPER_LAW, EXACT_SCALING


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
    max_bound_ratio: float
    first: str
    """Task that settled first (named start) or ``"k/n"`` high-priority-first counts."""
    runs: int

    @property
    def name(self) -> str:
        return variant_name(self.label, self.priority)


@dataclass(frozen=True)
class Headline:
    """The scenario of the summary figure and its lines."""

    title: str
    random: bool
    lines: list[HeadlineLine]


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
    """The summary figure's scenario and one line per law and priority (``None``: no run ok).

    The scenario is on the kinematic plant (if any ran): the first named start that
    disturbs both tasks, else the random starts (medians over their runs).
    """
    found = _headline_rows(rows)
    if found is None:
        return None
    key, rs = found
    random = key[2] == "random"
    lines = []
    for (label, prio), vr in group_rows(rs, variant).items():
        if random:
            tested = [r for r in vr if observed_order(r) != TRIVIAL]
            first = ("-" if prio == "none"
                     else f"{sum(r['first'] == prio for r in tested)}/{len(tested)}")
        else:
            first = observed_order(vr[0])
        lines.append(HeadlineLine(
            label, str(vr[0]["controller"]), prio,
            nanmedian(r["settle_position"] for r in vr),
            nanmedian(r["settle_heading"] for r in vr),
            nanmedian(r["bound_use_saturated"] for r in vr),
            max(r["max_bound_ratio"] for r in vr), first, len(vr)))
    title = scenario_title(key)
    return Headline(title + (" (medians over the runs)" if random else ""), random, lines)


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
        sigma = next((ln for (c, _, p), ln in by.items() if c == SIGMA and p == prio), None)
        if sigma is None:
            continue
        attr = f"settle_{prio}"
        low = "heading" if prio == "position" else "position"
        ts = getattr(sigma, attr)
        others = [ln for (c, _, p), ln in by.items() if p == prio and c != SIGMA
                  and c in (EXACT, *OPTIMAL_REFERENCES)]
        if not others:
            continue
        parts = [f"{ln.label} {getattr(ln, attr):.2f} s ({_pct_longer(ts, getattr(ln, attr))})"
                 for ln in others]
        low_parts = [f"{ln.label} {getattr(ln, f'settle_{low}'):.2f} s" for ln in others]
        out.append(f"{prio.capitalize()} priority, {'median ' if h.random else ''}settling of "
                   f"the high-priority {prio}: sigma {ts:.2f} s against {_join(parts)}; of the "
                   f"{low}: sigma {getattr(sigma, f'settle_{low}'):.2f} s against "
                   f"{_join(low_parts)}.")
    uses = [ln for ln in h.lines if ln.controller in (SIGMA, EXACT, *OPTIMAL_REFERENCES)
            and math.isfinite(ln.bound_use)]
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
            sigma, exact = by.get((SIGMA, prio)), by.get((EXACT, prio))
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
    found = _headline_rows(rows)
    # The decoupling test on the headline robot, reference and plant (all of them: Findings).
    same = ([r for r in rows if scenario_of(r)[:2] == found[0][:2]
             and r["plant"] == found[0][3]] if found else [])
    sections = [
        ("Wheel slip: contact physics against the no-slip plant", study_answers(rows)),
        ("Which task settles first (every scenario; runs that test the order)",
         _order_numbers(rows)),
        (f"Decoupling ({found[0][3]} plant)" if found else "Decoupling",
         decoupling_findings(same, heading_tol, position_tol)),
        ("How conservative is sigma? (the scenario of the figure)",
         _conservatism(h) if h else []),
        ("Sigma against exact on every robot", _across_robots(rows)),
        ("What the motor-driven plants change", _plant_changes(rows)),
    ]
    return [(t, s) for t, s in sections if s]
