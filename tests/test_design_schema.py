"""The [design] section: every bad key is an error naming the file, the field and the fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from qpguide.design import parse_design
from qpguide.design.schema import DERIVED_METRICS, NUMERIC_METRICS
from qpguide.errors import StudyError
from qpguide.studies.schema import load_study
from tests.test_design import study_text

GOOD = {
    "": 'controller = "sigma"\npriority = "position"\nobjective = "settle_position"\n'
        'aggregate = "max"\nconstraints = ["first == priority", "max_bound_ratio <= 1.0"]',
    "variables": 'kr = [0.5, 8.0]\nkphi = { bounds = [0.5, 8.0], scale = "log" }',
    "optimizer": 'method = "differential_evolution"\nseed = 1\nmaxiter = 30',
}


def section(**changes: str) -> str:
    """The example [design] section with tables replaced (``""``: the top table)."""
    parts = {**GOOD, **changes}
    out = f"[design]\n{parts['']}\n"
    for name in ("variables", "optimizer", "pareto", "sensitivity"):
        if parts.get(name) is not None:
            out += f"[design.{name}]\n{parts[name]}\n"
    return out


def parse(tmp_path: Path, text: str) -> object:
    p = tmp_path / "study.toml"
    p.write_text(study_text(text), encoding="utf-8")
    return parse_design(load_study(p))


def test_the_issues_example_parses(tmp_path: Path) -> None:
    d = parse(tmp_path, section())
    assert [p.key for p in d.problems] == ["sigma.position"]  # type: ignore[attr-defined]
    kr, kphi = d.problems[0].variables  # type: ignore[attr-defined]
    assert (kr.name, kr.lo, kr.hi, kr.scale) == ("kr", 0.5, 8.0, "linear")
    assert (kphi.scale, kphi.unit_bounds) == ("log", pytest.approx((-0.30103, 0.90309),
                                                                     abs=1e-5))
    assert [c.text for c in d.constraints] == ["first == priority",  # type: ignore[attr-defined]
                                               "max_bound_ratio <= 1.0"]


def test_lists_of_controllers_and_priorities_make_one_problem_each(tmp_path: Path) -> None:
    top = GOOD[""].replace('controller = "sigma"', 'controller = ["sigma", "exact"]') \
        .replace('priority = "position"', 'priority = ["position", "heading"]')
    variables = GOOD["variables"] + '\nc1 = { bounds = [0.5, 1.0], controllers = ["sigma"] }'
    d = parse(tmp_path, section(**{"": top, "variables": variables}))
    keys = [p.key for p in d.problems]  # type: ignore[attr-defined]
    assert keys == ["sigma.position", "sigma.heading", "exact.position", "exact.heading"]
    names = {p.key: [v.name for v in p.variables] for p in d.problems}  # type: ignore[attr-defined]
    assert names["sigma.heading"] == ["kr", "kphi", "c1"]
    assert names["exact.heading"] == ["kr", "kphi"]


def test_every_metric_of_the_table_and_the_derived_ones_may_be_named() -> None:
    assert {"settle_position", "iae_heading", "max_bound_ratio", "traction_peak",
            "command_tv", "peak_wheel_accel"} <= set(NUMERIC_METRICS)
    assert "first" not in NUMERIC_METRICS
    assert set(DERIVED_METRICS) == {"settle_high", "settle_low", "iae_high", "iae_low"}


BAD = [
    # (changes, field, words in the problem or the fix)
    ({"": GOOD[""].replace("settle_position", "settle_positon")}, "design.objective",
     ["unknown metric 'settle_positon'", "did you mean 'settle_position'?"]),
    ({"": GOOD[""].replace('"max"', '"median"')}, "design.aggregate",
     ["unknown value", "use one of max, mean, quantile"]),
    ({"": GOOD[""].replace('"max"', '"quantile"')}, "design.q", ["is missing"]),
    ({"": GOOD[""] + "\nq = 0.5"}, "design.q", ["applies to aggregate = \"quantile\" only"]),
    ({"": GOOD[""].replace('"sigma"', '"sigmaa"')}, "design.controller",
     ["no [[controller]] labelled 'sigmaa'", "use one of exact, sigma"]),
    ({"": GOOD[""].replace('"max_bound_ratio <= 1.0"', '"max_bound_ration <= 1.0"')},
     "design.constraints[1]", ["unknown metric 'max_bound_ration'"]),
    ({"": GOOD[""].replace('"max_bound_ratio <= 1.0"', '"max_bound_ratio ~ 1.0"')},
     "design.constraints[1]", ["cannot read", "first == priority"]),
    ({"": GOOD[""].replace('"first == priority"', '"first == heading"')},
     "design.constraints[0]", ["the order constraint is \"first == priority\""]),
    ({"": GOOD[""].replace('"max_bound_ratio <= 1.0"', '"max_bound_ratio <= one"')},
     "design.constraints[1]", ["'one' is not a number"]),
    ({"": GOOD[""] + '\nobjectives = "x"'}, "design.objectives",
     ["unknown key", "did you mean 'objective'?"]),
    ({"variables": "kr = [8.0, 0.5]"}, "design.variables.kr", ["lo < hi"]),
    ({"variables": "kr = [2.0]"}, "design.variables.kr", ["must be [lo, hi]"]),
    ({"variables": 'kr = { bounds = [0.0, 8.0], scale = "log" }'},
     "design.variables.kr.bounds", ["a log scale needs lo > 0"]),
    ({"variables": 'kr = { bounds = [0.5, 8.0], scale = "ln" }'},
     "design.variables.kr.scale", ["use one of linear, log"]),
    ({"variables": "kr = [0.5, 5000.0]"}, "design.variables.kr", ["0.001..1000"]),
    ({"variables": "c1 = [0.5, 1.5]"}, "design.variables.c1", ["in (0, 1]"]),
    ({"variables": "horizon = [5, 40]"}, "design.variables.horizon",
     ["controller 'sigma' (sigma) has no option 'horizon'", "c1"]),
    ({"variables": 'kr = { bounds = [0.5, 8.0], controllers = ["exact"] }'},
     "design.variables.kr.controllers", ["'exact' is not a controller of the design"]),
    ({"variables": 'kr = { bounds = [0.5, 8.0], step = 1 }'}, "design.variables.kr.step",
     ["unknown key"]),
    ({"variables": ""}, "design.variables", ["has no variable"]),
    ({"variables": None}, "design.variables", ["is missing", "kr = [0.5, 8.0]"]),
    ({"optimizer": 'method = "anneal"'}, "design.optimizer.method",
     ["use one of differential_evolution, grid"]),
    ({"optimizer": 'method = "grid"\nmaxiter = 3'}, "design.optimizer.maxiter",
     ["differential_evolution\" only"]),
    ({"optimizer": 'points = 5'}, "design.optimizer.points", ["\"grid\" only"]),
    ({"optimizer": 'method = "grid"\npoints = 1000\n'}, "design.optimizer.points",
     ["candidates, more than 100000"]),
    ({"optimizer": "seed = -1"}, "design.optimizer.seed", ["must be >= 0"]),
    ({"pareto": 'objective = "effort"'}, "design.pareto.objective", ["unknown metric"]),
    ({"pareto": "objective = [1]"}, "design.pareto.objective", ["must be a string, got [1]"]),
    ({"": GOOD[""].replace('objective = "settle_position"', "objective = { a = 1 }")},
     "design.objective", ["must be a string"]),
    ({"pareto": 'objective = "command_tv"\npoints = 4'}, "design.pareto.points",
     ["\"epsilon\" only"]),
    ({"sensitivity": "points = 2"}, "design.sensitivity.points", ["show no curve"]),
]


@pytest.mark.parametrize("changes, field, words", BAD,
                         ids=[f"{b[1]}-{i}" for i, b in enumerate(BAD)])
def test_bad_sections_name_the_file_the_field_and_the_fix(
        tmp_path: Path, changes: dict[str, str | None], field: str, words: list[str]) -> None:
    with pytest.raises(StudyError) as info:
        parse(tmp_path, section(**changes))  # type: ignore[arg-type]
    msg = str(info.value)
    assert msg.startswith(str(tmp_path / "study.toml") + ": ")
    assert f"field '{field}'" in msg
    for w in words:
        assert w in msg


def test_a_design_that_is_not_a_table_is_refused_by_the_study(tmp_path: Path) -> None:
    p = tmp_path / "study.toml"
    p.write_text('design = "sigma"\n' + study_text(""), encoding="utf-8")
    with pytest.raises(StudyError, match=r"field 'design': must be a table"):
        load_study(p)


def test_derived_metrics_need_a_task_priority_law(tmp_path: Path) -> None:
    text = study_text("").replace('name = "exact"', 'name = "clip"') + section(**{
        "": 'controller = "clip"\nobjective = "settle_high"'})
    p = tmp_path / "study.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(StudyError, match=r"field 'design.objective': 'settle_high' needs"):
        parse_design(load_study(p))
