"""``qpguide tune``: the verb, the design folder, its report and the tuned study file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pypdf import PdfReader

from qpguide.cli import main
from tests.test_design import DESIGN, study_text
from tests.test_studies import folder_state

PARETO = """
[design.pareto]
objective = "command_tv"
aggregate = "max"
"""


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    tmp = tmp_path_factory.mktemp("tune")
    study = tmp / "deadbeat.toml"
    design = DESIGN.format(optimizer='method = "grid"\npoints = 9', constraints="",
                           sensitivity=5) + PARETO
    study.write_text(study_text(design), encoding="utf-8")
    return study, str(tmp / "design")


def test_tune_writes_the_design_folder_and_its_report(
        tuned: tuple[Path, str], capsys: pytest.CaptureFixture[str]) -> None:
    study, out = tuned
    assert main(["tune", str(study), "-o", out, "--jobs", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "sigma.position" in text and "kr = 10" in text and "tuned study:" in text
    root = Path(out)
    for name in ("design.json", "evaluations.json", "evaluations.csv", "report.pdf",
                 "tuned/deadbeat_sigma_position.toml", "evaluations/metrics.csv"):
        assert (root / name).is_file(), name
    doc = json.loads((root / "design.json").read_text())
    problem = doc["problems"][0]
    assert problem["best"] == {"kr": 10.0} and problem["status"] == "ok"
    assert len(problem["best_evaluation"]["scenarios"]) == 2
    assert problem["pareto"] and set(problem["sensitivity"]) == {"kr"}
    # the evaluations folder's table holds every run evaluated: 9 grid points x 2 scenarios
    # (the baseline kr = 2 is a grid point; the sweep adds points between grid points)
    n_runs = doc["timing"]["runs"]
    assert len((root / "evaluations" / "metrics.csv").read_text().splitlines()) == n_runs + 1
    reader = PdfReader(root / "report.pdf")
    assert reader.metadata is not None
    assert reader.metadata.title == "qpguide design report: deadbeat"
    first = reader.pages[0].extract_text()
    assert "tuned against the study's values" in first


def test_report_verb_renders_a_design_folder_reproducibly(
        tuned: tuple[Path, str], capsys: pytest.CaptureFixture[str]) -> None:
    study, out = tuned
    if not (Path(out) / "design.json").exists():
        assert main(["tune", str(study), "-o", out, "--jobs", "1", "--quiet",
                     "--no-report"]) == 0
    pdf = Path(out) / "again.pdf"
    assert main(["report", out, "-o", str(pdf)]) == 0
    assert "report:" in capsys.readouterr().out
    assert pdf.read_bytes() == (Path(out) / "report.pdf").read_bytes()
    sections = [p.extract_text() for p in PdfReader(pdf).pages]
    assert any("Pareto front" in s for s in sections)
    assert any("sensitivity around the optimum" in s for s in sections)


def test_tune_again_reuses_every_run(tuned: tuple[Path, str],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    study, out = tuned
    assert main(["tune", str(study), "-o", out, "--jobs", "1", "--quiet",
                 "--no-report"]) == 0
    assert "(0 runs simulated," in capsys.readouterr().out


def test_tune_again_on_a_finished_folder_changes_no_file(
        tuned: tuple[Path, str], capsys: pytest.CaptureFixture[str]) -> None:
    study, out = tuned
    command = ["tune", str(study), "-o", out, "--jobs", "1", "--quiet"]
    if not (Path(out) / "report.pdf").exists():
        assert main(command) == 0
    before = folder_state(Path(out))
    timing = json.loads((Path(out) / "design.json").read_text())["timing"]
    capsys.readouterr()
    assert main(command) == 0
    printed = capsys.readouterr().out
    assert "(0 runs simulated," in printed and "is up to date" in printed
    assert folder_state(Path(out)) == before
    assert timing["executed"] > 0 and timing["invocations"][-1]["executed"] == timing["executed"]


def test_an_infeasible_design_exits_2_naming_the_constraint(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "s.toml"
    study.write_text(study_text(DESIGN.format(optimizer='method = "grid"\npoints = 3',
                                              constraints='"max_bound_ratio <= 0.001"',
                                              sensitivity=0)), encoding="utf-8")
    assert main(["tune", str(study), "-o", str(tmp_path / "d"), "--quiet",
                 "--no-report"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"qpguide tune: error: {study}: field 'design.constraints'")


def test_tune_refuses_a_bad_section_before_running_anything(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "s.toml"
    study.write_text(study_text(DESIGN.format(optimizer='method = "grid"\npoints = 3',
                                              constraints="", sensitivity=0)
                                .replace("kr = [2.0, 18.0]", "kr = [18.0, 2.0]")),
                     encoding="utf-8")
    assert main(["tune", str(study), "-o", str(tmp_path / "d")]) == 2
    assert "field 'design.variables.kr': must have lo < hi" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_the_shipped_design_study_parses() -> None:
    from qpguide.design import parse_design
    from qpguide.studies.expand import expand
    from qpguide.studies.schema import load_study
    from tests.factories import STUDIES

    study = load_study(STUDIES / "tune_paper.toml")
    design = parse_design(study)
    assert [p.key for p in design.problems] == ["sigma.position", "sigma.heading",
                                                "exact.position", "exact.heading"]
    assert [v.name for v in design.problems[0].variables] == ["kr", "kphi", "c1"]
    assert len(expand(study)) == 20  # 5 scenarios x 2 laws x 2 priorities
