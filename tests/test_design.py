"""Controller design by optimisation (qpguide.design): optimum, seeds, resume, constraints.

The test problem has its optimum in closed form: on the kinematic plant at a
constant reference, an unsaturated position error obeys ``e[k+1] = (1 - kr dt)
e[k]``, so the trapezoidal IAE is ``dt e0 (1 + r) / (2 (1 - r))`` with ``r = |1 -
kr dt|`` (times ``1 - r^K`` over ``K`` steps): least at the dead-beat gain ``kr = 1 /
dt`` (10 /s at dt = 0.1 s), where it is ``dt e0 / 2``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest

from qpguide.design import InfeasibleDesignError, tune
from qpguide.design.result import in_bounds
from qpguide.studies.schema import load_study
from tests.factories import laws, study_preamble

DT = 0.1
E0 = (0.02, 0.015)  # initial position errors of the two scenarios [m]


def study_text(design: str, name: str = "deadbeat") -> str:
    """Two kinematic runs of sigma at a constant reference, plus ``design``."""
    return (study_preamble(name, duration=2.0, dt=DT) + laws("sigma", "exact") + f"""
[[reference]]
name = "still"
type = "constant_pose"
[[initial]]
name = "x"
pose = [{E0[0]}, 0.0, 0.0]
[[initial]]
name = "y"
pose = [0.0, -{E0[1]}, 0.0]
{design}
""")


DESIGN = """
[design]
controller = "sigma"
priority = "position"
objective = "iae_position"
aggregate = "max"
constraints = [{constraints}]
[design.variables]
kr = [2.0, 18.0]
[design.optimizer]
{optimizer}
[design.sensitivity]
points = {sensitivity}
"""


def write(tmp_path: Path, optimizer: str, constraints: str = "", sensitivity: int = 0,
          name: str = "deadbeat") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(study_text(DESIGN.format(optimizer=optimizer, constraints=constraints,
                                          sensitivity=sensitivity), name), encoding="utf-8")
    return p


GRID = 'method = "grid"\npoints = 81'          # kr = 2.0, 2.2, ..., 18.0
DE = 'method = "differential_evolution"\nseed = 3\nmaxiter = 12\npopsize = 6\ntol = 0'


STEPS = 20  # duration / dt


def closed_form_iae(kr: float, e0: float) -> float:
    """Trapezoidal IAE of ``|e[k]| = r^k e0`` over the run's ``STEPS`` steps."""
    r = abs(1.0 - kr * DT)
    return DT * e0 * (1.0 + r) / 2.0 * (1.0 - r ** STEPS) / (1.0 - r)


def test_grid_finds_the_dead_beat_gain(tmp_path: Path) -> None:
    result = tune(write(tmp_path, GRID), tmp_path / "out")
    assert result.best == {"kr": 10.0}
    assert result.objective == pytest.approx(DT * max(E0) / 2, rel=1e-9)
    # every grid point matches the closed form (unsaturated, so the law is exactly linear)
    for ev in result.history:
        kr = ev.values["kr"]
        assert ev.objective == pytest.approx(closed_form_iae(kr, max(E0)), rel=1e-6)


def test_differential_evolution_finds_the_grid_optimum(tmp_path: Path) -> None:
    result = tune(write(tmp_path, DE), tmp_path / "out")
    assert result.best is not None
    assert abs(result.best["kr"] - 10.0) < 0.2
    assert result.objective <= DT * max(E0) / 2 * 1.05
    # the batches are DE's populations: one runner call per generation
    assert {e.batch for e in result.history} == set(range(13))


def test_same_seed_same_design(tmp_path: Path) -> None:
    study = write(tmp_path, DE.replace("maxiter = 12", "maxiter = 4"))
    a = tune(study, tmp_path / "a")
    b = tune(study, tmp_path / "b")
    assert a.best == b.best
    assert [e.values for e in a.history] == [e.values for e in b.history]
    assert [e.objective for e in a.history] == [e.objective for e in b.history]


def test_an_interrupted_design_resumes_from_its_stored_evaluations(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import qpguide.design.evaluate as evaluate

    study = write(tmp_path, DE.replace("maxiter = 12", "maxiter = 4"))
    whole = tune(study, tmp_path / "whole")
    real = evaluate.run_specs
    calls = {"n": 0}

    def interrupted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(evaluate, "run_specs", interrupted)
    with pytest.raises(KeyboardInterrupt):
        tune(study, tmp_path / "resumed")
    monkeypatch.setattr(evaluate, "run_specs", real)
    resumed = tune(study, tmp_path / "resumed")
    first_two = sum(1 for e in whole.history if e.batch < 2) * len(E0)
    assert resumed.reused == first_two
    assert resumed.executed == len(whole.history) * len(E0) - first_two
    assert resumed.best == whole.best
    assert [e.values for e in resumed.history] == [e.values for e in whole.history]


def test_a_constraint_violated_in_one_scenario_rejects_the_design(tmp_path: Path) -> None:
    bound = 0.25
    result = tune(write(tmp_path, GRID, f'"max_bound_ratio <= {bound}"'), tmp_path / "out")
    split = 0
    for ev in result.history:
        ok = [r["max_bound_ratio"] <= bound for r in ev.rows]
        assert ev.feasible == all(ok)
        split += any(ok) and not all(ok)
    assert split > 0  # some designs pass in one scenario and fail in the other
    feasible = [e.values["kr"] for e in result.history if e.feasible]
    assert result.best == {"kr": max(feasible)}  # the constrained optimum sits on the bound
    assert result.best["kr"] < 10.0
    assert all(r["max_bound_ratio"] <= bound for r in result.scenarios)


def test_an_infeasible_design_names_the_file_the_field_and_the_fix(tmp_path: Path) -> None:
    study = write(tmp_path, 'method = "grid"\npoints = 5', '"max_bound_ratio <= 0.001"')
    with pytest.raises(InfeasibleDesignError) as info:
        tune(study, tmp_path / "out")
    msg = str(info.value)
    assert str(study) in msg and "field 'design.constraints'" in msg
    assert "max_bound_ratio <= 0.001" in msg and "fix:" in msg
    assert (tmp_path / "out" / "design.json").is_file()  # the history is kept


def test_the_tuned_study_runs_the_best_design(tmp_path: Path) -> None:
    from qpguide.studies.runner import run_study

    result = tune(write(tmp_path, 'method = "grid"\npoints = 9', sensitivity=5),
                  tmp_path / "out")
    problem = result.problems["sigma.position"]
    assert problem.tuned_study is not None
    tuned = load_study(problem.tuned_study)
    assert tuned.design is None and tuned.kr == result.best["kr"]  # type: ignore[index]
    assert [c.label for c in tuned.controllers] == ["sigma"]
    rows = run_study(tuned, tmp_path / "rerun", progress=False).rows
    assert [r["iae_position"] for r in rows] == [r["iae_position"] for r in result.scenarios]
    # the sweeps pass through the optimum, within the bounds
    for name, sweep in problem.sensitivity.items():
        assert result.best[name] in [e.values[name] for e in sweep]  # type: ignore[index]
        assert all(in_bounds(problem.problem, e.values) for e in sweep)


def test_the_baseline_is_the_studys_own_gains(tmp_path: Path) -> None:
    result = tune(write(tmp_path, 'method = "grid"\npoints = 3'), tmp_path / "out")
    base = result.problems["sigma.position"].baseline
    assert base is not None and base.values == {"kr": 2.0} and base.role == "baseline"
    assert base.objective == pytest.approx(closed_form_iae(2.0, max(E0)), rel=1e-6)


@pytest.mark.parametrize("aggregate, expect", [
    ('aggregate = "mean"', lambda kr: sum(closed_form_iae(kr, e) for e in E0) / 2),
    ('aggregate = "quantile"\nq = 0.0', lambda kr: min(closed_form_iae(kr, e) for e in E0)),
])
def test_mean_and_quantile_aggregate_over_the_scenarios(
        tmp_path: Path, aggregate: str, expect: Callable[[float], float]) -> None:
    p = write(tmp_path, 'method = "grid"\npoints = 3')
    p.write_text(p.read_text().replace('aggregate = "max"', aggregate))
    result = tune(p, tmp_path / "out")
    for ev in result.history:
        assert ev.objective == pytest.approx(expect(ev.values["kr"]), rel=1e-6)


def test_tune_without_a_design_section_says_what_to_add(tmp_path: Path) -> None:
    from qpguide.errors import StudyError

    p = tmp_path / "plain.toml"
    p.write_text(study_text(""), encoding="utf-8")
    with pytest.raises(StudyError, match=r"field 'design': is missing \(add a \[design\]"):
        tune(p, tmp_path / "out")


def test_objective_of_unsettled_runs_is_the_duration(tmp_path: Path) -> None:
    p = write(tmp_path, 'method = "grid"\npoints = 2')
    p.write_text(p.read_text().replace('objective = "iae_position"',
                                       'objective = "settle_heading"')
                 .replace("duration = 2.0", "duration = 0.2"))
    result = tune(p, tmp_path / "out")
    assert all(math.isfinite(e.objective) for e in result.history)


def test_problems_searched_side_by_side_give_what_each_gives_alone(tmp_path: Path) -> None:
    opt = DE.replace("maxiter = 12", "maxiter = 3")
    both = write(tmp_path, opt, name="both")
    both.write_text(both.read_text().replace('controller = "sigma"',
                                             'controller = ["sigma", "exact"]'))
    together = tune(both, tmp_path / "together")
    assert list(together.problems) == ["sigma.position", "exact.position"]
    alone = tune(write(tmp_path, opt, name="alone"), tmp_path / "alone")
    a, b = together["sigma.position"], alone["sigma.position"]
    assert a.best == b.best
    assert [(e.values, e.batch, e.objective) for e in a.history] == \
        [(e.values, e.batch, e.objective) for e in b.history]
    with pytest.raises(Exception, match="2 problems"):
        _ = together.best


def test_side_by_side_hands_a_solvers_error_back() -> None:
    from qpguide.design.lockstep import run_side_by_side

    def good(submit):  # type: ignore[no-untyped-def]
        return submit([1, 2]) + submit([3])

    def bad(submit):  # type: ignore[no-untyped-def]
        submit([10])
        raise ValueError("boom")

    calls: list[list[int]] = []

    def evaluate(requests: list[int]) -> list[int]:
        calls.append(sorted(requests))
        return [2 * r for r in requests]

    assert run_side_by_side([good, good], evaluate) == [[2, 4, 6], [2, 4, 6]]
    assert calls == [[1, 1, 2, 2], [3, 3]]  # one evaluation per round of batches
    with pytest.raises(ValueError, match="boom"):
        run_side_by_side([good, bad], evaluate)


def test_the_epsilon_constraint_front_adds_searches_under_levels_of_the_second(
        tmp_path: Path) -> None:
    p = write(tmp_path, DE.replace("maxiter = 12", "maxiter = 2"))
    p.write_text(p.read_text() + '\n[design.pareto]\nobjective = "max_bound_ratio"\n'
                 'method = "epsilon"\npoints = 3\nmaxiter = 1\n')
    problem = tune(p, tmp_path / "out").problems["sigma.position"]
    assert any(e.role == "pareto" for e in problem.history)
    front = problem.pareto
    assert len(front) >= 2
    feasible = [e for e in problem.history if e.feasible and in_bounds(problem.problem,
                                                                        e.values)]
    for f in front:  # no feasible design is better in both objectives
        assert not any(e.objective < f.objective and e.score.second < f.score.second
                       for e in feasible)
