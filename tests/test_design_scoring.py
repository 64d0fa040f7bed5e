"""Scoring rules of a design: the order constraint, unsettled runs, the Pareto front."""

from __future__ import annotations

import math

import pytest

from qpguide.design.evaluate import Evaluation
from qpguide.design.pareto import best_of, nondominated
from qpguide.design.scoring import Score, order_violation, scenario_value

NAN = math.nan


def row(priority: str, ts_p: float, ts_h: float) -> dict[str, object]:
    return {"run_id": "r", "priority": priority, "settle_position": ts_p,
            "settle_heading": ts_h, "plant": "kinematic"}


@pytest.mark.parametrize("priority, ts_p, ts_h, violation", [
    ("position", 5.0, 7.0, 0.0),      # decided, high first: passes
    ("position", 7.0, 5.0, 2.0),      # low first by 2 s: fails by 2 s
    ("heading", 7.0, 5.0, 0.0),
    ("heading", 5.0, 7.0, 2.0),
    ("position", 6.0, 6.0, 0.0),      # a tie passes
    ("position", 6.0, 0.0, 0.0),      # low never left its tolerance (position_only start)
    ("heading", 0.0, 3.0, 0.0),       # the same under heading priority
    ("heading", 0.5, 3.0, 2.5),       # low left its tolerance and settled first: fails
    ("position", NAN, 5.0, 30.0 + 25.0),   # unsettled high: duration + the lead
    ("position", 5.0, NAN, 30.0),          # unsettled low
])
def test_the_order_constraint(priority: str, ts_p: float, ts_h: float,
                              violation: float) -> None:
    assert order_violation(row(priority, ts_p, ts_h), 30.0) == pytest.approx(violation)


def test_an_unsettled_settling_time_counts_as_the_duration() -> None:
    r = row("position", NAN, 2.0)
    assert scenario_value(r, "settle_position", 30.0) == 30.0
    assert scenario_value(r, "settle_high", 30.0) == 30.0
    assert scenario_value(r, "settle_low", 30.0) == 2.0
    assert scenario_value({**r, "priority": "heading"}, "settle_high", 30.0) == 2.0


def test_a_metric_the_plant_does_not_measure_is_an_error() -> None:
    from qpguide.errors import StudyError

    r = {**row("position", 1.0, 1.0), "traction_peak": NAN}
    with pytest.raises(StudyError, match="'traction_peak' is not defined .*'kinematic'"):
        scenario_value(r, "traction_peak", 30.0, "s.toml: field 'design.constraints[0]'")


def ev(i: int, objective: float, second: float, feasible: bool = True) -> Evaluation:
    violations = {"c": 0.0 if feasible else 1.0}
    return Evaluation("p", f"d{i}", {"kr": float(i)}, "search", 0, i,
                      Score(objective, second, violations))


def test_the_front_holds_exactly_the_non_dominated_feasible_designs() -> None:
    evs = [ev(0, 5.0, 9.0), ev(1, 6.0, 4.0), ev(2, 7.0, 5.0), ev(3, 4.0, 20.0),
           ev(4, 3.0, 1.0, feasible=False), ev(5, 6.0, 4.0), ev(6, 8.0, 3.0)]
    front = nondominated(evs)
    assert [e.index for e in front] == [3, 0, 1, 6]
    for e in evs:
        if e.feasible and e not in front and e.index != 5:  # 5 duplicates 1
            assert any(f.objective <= e.objective and f.score.second <= e.score.second
                       for f in front)


def test_the_best_design_breaks_ties_by_the_second_objective() -> None:
    evs = [ev(0, 5.0, 9.0), ev(1, 5.0, 4.0), ev(2, 2.0, 1.0, feasible=False)]
    assert best_of(evs) is evs[1]
    assert best_of([evs[2]]) is None
