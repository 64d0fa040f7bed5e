"""Scoring a candidate: its metrics-table rows (one per scenario) -> objective, violations.

The rules for unsettled runs and the order constraint: ``docs/user-guide/design.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qpguide.design.schema import DERIVED_METRICS, Constraint, DesignSpec, Objective
from qpguide.errors import StudyError
from qpguide.results.table import with_order

__all__ = ["Score", "score", "scenario_value", "aggregate", "order_violation",
           "FAILED_VIOLATION"]

FAILED_VIOLATION = 1e6
"""Violation booked for a run that raised (every constraint), so it is never feasible."""


@dataclass(frozen=True)
class Score:
    """The verdict on one candidate: the aggregated objective (``inf`` if a run failed) and
    second objective (``[design.pareto]``), per constraint text the summed violation over
    the scenarios (0: holds) and the scenarios where it fails, and the errors of runs that
    raised."""

    objective: float
    second: float | None
    violations: dict[str, float]
    failing: dict[str, list[str]] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)

    @property
    def feasible(self) -> bool:
        return not self.errors and all(v == 0.0 for v in self.violations.values())

    @property
    def violation(self) -> float:
        return float(sum(self.violations.values()))


def _metric_name(metric: str, priority: str) -> str:
    if metric in DERIVED_METRICS:
        pos, head = DERIVED_METRICS[metric]
        return head if priority == "heading" else pos
    return metric


def scenario_value(row: Mapping[str, Any], metric: str, duration: float,
                   where: str = "") -> float:
    """The value of ``metric`` in one run (a settling time ``nan`` counts as ``duration``).

    Raises
    ------
    StudyError
        Any other metric is ``nan`` there (not defined on the run's plant); ``where``
        names the field.
    """
    name = _metric_name(metric, str(row.get("priority", "position")))
    v = float(row[name])
    if math.isnan(v):
        if name.startswith("settle_"):
            return float(duration)
        raise StudyError(f"{where}: metric {name!r} is not defined (nan) in run "
                         f"{row['run_id']} on plant '{row.get('plant', '?')}' (fix: use a "
                         "metric the scenario's plant measures, or drop that plant)")
    return v


def aggregate(values: Sequence[float], objective: Objective) -> float:
    """``max``, ``mean`` or the ``q``-quantile (linear interpolation) of ``values``."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return math.inf
    if objective.aggregate == "max":
        return float(a.max())
    if objective.aggregate == "mean":
        return float(a.mean())
    return float(np.quantile(a, objective.q))


def order_violation(row: Mapping[str, Any], duration: float) -> float:
    """Seconds by which the low-priority task settles before the high-priority one (0: passes).

    An unsettled run violates by ``duration`` plus the lead of the other task; a
    low-priority error that never left its tolerance (settling time 0) passes.
    """
    prio = str(row["priority"])
    ts_hi = float(row[_metric_name("settle_high", prio)])
    ts_lo = float(row[_metric_name("settle_low", prio)])
    unsettled = math.isnan(ts_hi) or math.isnan(ts_lo)
    c_hi = duration if math.isnan(ts_hi) else ts_hi
    c_lo = duration if math.isnan(ts_lo) else ts_lo
    if unsettled:
        return float(duration + max(0.0, c_hi - c_lo))
    if ts_lo == 0.0 or ts_lo >= ts_hi:
        return 0.0
    return float(ts_hi - ts_lo)


def _violation(row: Mapping[str, Any], c: Constraint, duration: float, where: str) -> float:
    if c.is_order:
        return order_violation(row, duration)
    v = scenario_value(row, c.metric, duration, where)
    b = c.bound
    if c.op == "<=":
        return max(0.0, v - b)
    if c.op == ">=":
        return max(0.0, b - v)
    if c.op == "<":
        return 0.0 if v < b else (v - b) + 1e-12
    if c.op == ">":
        return 0.0 if v > b else (b - v) + 1e-12
    return abs(v - b)


def score(rows: Sequence[Mapping[str, Any]], design: DesignSpec, duration: float,
          position_tol: float, heading_tol: float, margin: float,
          base_ids: Sequence[str] | None = None) -> Score:
    """Score the metrics-table rows of one candidate (one per scenario).

    ``duration`` [s] is the value of an unsettled settling time; the tolerances and
    ``margin`` (``order_margin``) make the ``order`` column; ``base_ids`` name the
    scenarios in ``failing`` (default: the run ids).
    """
    names = list(base_ids) if base_ids is not None else [str(r["run_id"]) for r in rows]
    ordered = with_order([dict(r) for r in rows], position_tol, heading_tol, margin)
    errors = [f"{n}: {r.get('error', '')}" for n, r in zip(names, ordered, strict=True)
              if r.get("status") != "ok"]
    ok = [(n, r) for n, r in zip(names, ordered, strict=True) if r.get("status") == "ok"]
    violations: dict[str, float] = {}
    failing: dict[str, list[str]] = {}
    for i, c in enumerate(design.constraints):
        where = f"{design.source}: field 'design.constraints[{i}]'"
        per = [(n, _violation(r, c, duration, where)) for n, r in ok]
        violations[c.text] = float(sum(v for _, v in per)) + FAILED_VIOLATION * len(errors)
        failing[c.text] = [n for n, v in per if v > 0.0]
    if errors:
        return Score(math.inf, math.inf if design.pareto else None, violations, failing,
                     errors)
    where = f"{design.source}: field 'design.objective'"
    objective = aggregate([scenario_value(r, design.objective.metric, duration, where)
                           for _, r in ok], design.objective)
    second = None
    if design.second is not None:
        p = design.second
        where = f"{design.source}: field 'design.pareto.objective'"
        second = aggregate([scenario_value(r, p.metric, duration, where) for _, r in ok], p)
    return Score(objective, second, violations, failing, [])
