"""The sensitivity sweeps go through the best design, and the search's convergence is the
search's alone.

The design problem is the dead-beat one of ``tests/test_design.py`` (IAE of an
unsaturated position error in closed form, least at ``kr = 1 / dt``) with a
coarse grid, kr = 3, 8, 13, 18: the search's best is kr = 8, and the first
sweep through it (kr = 4.25 ... 11.75 in steps of 1.875) holds kr = 9.875,
closer to the dead-beat 10 and so better.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import qpguide.design.sensitivity as sensitivity
from qpguide.design import tune
from qpguide.design.result import ProblemResult
from qpguide.reporting.design_pages import (
    DesignFolder,
    design_pages,
    design_tables,
    found_by,
    search_evaluations,
)
from tests.test_design import DESIGN as BASE_DESIGN
from tests.test_design import E0, closed_form_iae, study_text

DESIGN = BASE_DESIGN.format(optimizer='method = "grid"\npoints = 4', constraints="",
                            sensitivity=5).replace("kr = [2.0, 18.0]", "kr = [3.0, 18.0]")
"""The dead-beat design on a grid of 4 points, with 5-point sweeps of span 0.25."""

GRID = [3.0, 8.0, 13.0, 18.0]


def tuned(tmp_path: Path) -> tuple[ProblemResult, DesignFolder]:
    study = tmp_path / "recentre.toml"
    study.write_text(study_text(DESIGN, "recentre"), encoding="utf-8")
    result = tune(study, tmp_path / "out")
    return result["sigma.position"], DesignFolder(tmp_path / "out")


def iae(kr: float) -> float:
    return closed_form_iae(kr, max(E0))


def test_a_sweep_point_that_beats_the_search_becomes_the_centre_of_the_sweeps(
        tmp_path: Path) -> None:
    pr, folder = tuned(tmp_path)
    # the search alone would pick kr = 8; the first sweep finds 9.875, the second (through
    # 9.875) nothing better
    assert min(GRID, key=iae) == 8.0 and iae(9.875) < iae(8.0)
    assert pr.best == {"kr": 9.875}
    assert pr.objective == pytest.approx(iae(9.875), rel=1e-6)
    assert pr.best_evaluation is not None and pr.best_evaluation.role == "sensitivity"
    assert pr.sensitivity_center is pr.best_evaluation
    assert pr.sensitivity_rounds == 2
    assert [e.values["kr"] for e in pr.sensitivity["kr"]] == [6.125, 8.0, 9.875, 11.75, 13.625]
    # the folder, the report's table and the command line's table (the same table) agree
    problem = folder.problems[0]
    assert problem["best"] == {"kr": 9.875}
    assert problem["sensitivity_center"] == problem["best_evaluation"]["candidate"]
    row = design_tables(folder)[0].rows[0]
    assert "kr = 9.875" in row and "sweeps (2 rounds)" in row and found_by(problem) in row


def test_the_convergence_counts_the_search_only(tmp_path: Path) -> None:
    pr, folder = tuned(tmp_path)
    conv = folder.problems[0]["convergence"]
    assert [c["evaluations"] for c in conv] == [len(GRID)]  # one batch: the grid
    assert conv[-1]["best"] == pytest.approx(iae(8.0), rel=1e-6)
    searched = search_evaluations(folder.of("sigma.position"))
    assert sorted(e["values"]["kr"] for e in searched) == GRID
    assert {e["role"] for e in folder.of("sigma.position")} == {"baseline", "search",
                                                                 "sensitivity"}
    # the sweeps' points are in the history, not in the convergence
    assert len(pr.history) > len(GRID) + 1


def test_a_capped_sweep_says_that_it_found_a_better_design(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sensitivity, "MAX_SWEEP_ROUNDS", 1)
    pr, folder = tuned(tmp_path)
    assert pr.sensitivity_rounds == 1
    assert pr.best == {"kr": 9.875}
    assert pr.sensitivity_center is not None and pr.sensitivity_center.values == {"kr": 8.0}
    doc = json.loads((tmp_path / "out" / "design.json").read_text(encoding="utf-8"))
    assert doc["problems"][0]["sensitivity_center"] == pr.sensitivity_center.candidate
    note = design_tables(folder)[0].note
    assert "sigma.position: the last round of sweeps allowed (1 round) found a better " \
           "design than its centre" in note
    assert math.isfinite(pr.objective)
    sections = [section for section, _ in design_pages(folder)]
    assert "sigma.position: sensitivity" in sections
