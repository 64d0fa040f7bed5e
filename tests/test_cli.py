"""``qpguide run`` and ``qpguide report`` end to end, in process."""

from __future__ import annotations

import contextlib
import hashlib
import io
from pathlib import Path

import pytest

from qpguide.cli import main
from qpguide.results.table import read_csv

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"

STUDY = """
name = "cli_tiny"
description = "a tiny study through the command line"
robots = ["{robot}"]
duration = 12.0
dt = 0.02
[tolerances]
position = 0.02
heading = 0.02
[[controller]]
name = "clip"
[[controller]]
name = "sigma"
[[reference]]
name = "circle"
type = "circle"
radius = 1.0
speed = 0.2
[[initial]]
name = "paper"
pose = [-1.0, -1.0, 90.0]
"""


@pytest.fixture(scope="module")
def ran(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    tmp = tmp_path_factory.mktemp("cli")
    models = tmp / "models"
    models.mkdir()
    (models / "volksbot.toml").write_bytes((MODELS / "volksbot.toml").read_bytes())
    studies = tmp / "studies"
    studies.mkdir()
    # a path relative to the study file
    (studies / "cli_tiny.toml").write_text(STUDY.format(robot="../models/volksbot.toml"))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["run", str(studies / "cli_tiny.toml"), "-o", str(tmp / "results"),
                   "--report", str(tmp / "reports" / "cli_tiny.pdf"), "--quiet"])
    assert rc == 0
    return tmp, buf.getvalue()


def test_run_prints_the_metrics_table_and_writes_folder_and_report(
        ran: tuple[Path, str]) -> None:
    tmp, out = ran
    rows = read_csv(tmp / "results" / "metrics.csv")
    assert [r["run_id"] for r in rows] == [
        "volksbot.circle.paper.kinematic.clip.none",
        "volksbot.circle.paper.kinematic.sigma.position",
        "volksbot.circle.paper.kinematic.sigma.heading"]
    assert "study 'cli_tiny': 3 runs (3 executed, 0 reused, 0 failed)" in out
    assert "Metrics: robot volksbot, reference 'circle', initial 'paper', kinematic plant" in out
    sigma = rows[1]
    line = next(x for x in out.splitlines() if x.startswith("sigma") and "position" in x)
    assert f"{sigma['settle_position']:.2f}" in line and f"{sigma['iae_heading']:.2f}" in line
    assert "report: " in out and (tmp / "reports" / "cli_tiny.pdf").exists()
    for name in ("study.toml", "environment.json", "metrics.csv", "runs"):
        assert (tmp / "results" / name).exists()


def test_report_verb_rebuilds_the_same_pdf_and_its_text_has_the_numbers(
        ran: tuple[Path, str], capsys: pytest.CaptureFixture[str]) -> None:
    pypdf = pytest.importorskip("pypdf")
    tmp, _ = ran
    pdf = tmp / "again.pdf"
    assert main(["report", str(tmp / "results"), "-o", str(pdf)]) == 0
    assert "report:" in capsys.readouterr().out
    first = (tmp / "reports" / "cli_tiny.pdf").read_bytes()
    assert hashlib.sha256(pdf.read_bytes()).digest() == hashlib.sha256(first).digest()
    reader = pypdf.PdfReader(pdf)
    text = "\n".join(p.extract_text() for p in reader.pages)
    # title, robot, scenario x3, tables, findings, the conservatism step of the sigma run
    assert len(reader.pages) == 1 + 1 + 3 + 1 + 1 + 1
    rows = read_csv(tmp / "results" / "metrics.csv")
    for r in rows:
        assert f"{r['iae_position']:.2f}" in text
    assert "Findings" in text and "clip" in text


def test_reports_go_beside_their_results_by_default(ran: tuple[Path, str],
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Not into reports/, whose example reports are under version control."""
    tmp, _ = ran
    assert main(["report", str(tmp / "results")]) == 0
    assert (tmp / "results" / "report.pdf").exists()
    assert f"report: {tmp / 'results' / 'report.pdf'}" in capsys.readouterr().out


def test_check_model_takes_overrides(capsys: pytest.CaptureFixture[str]) -> None:
    vb = str(MODELS / "volksbot.toml")
    assert main(["check-model", vb]) == 0
    plain = capsys.readouterr().out
    assert main(["check-model", vb, "--set", "dynamics.mu=0.3"]) == 0
    slippery = capsys.readouterr().out
    assert "mu 0.6)" in plain and "mu 0.3)" in slippery
    assert main(["check-model", vb, "--set", "dynamics.mu"]) == 2
    assert "give KEY=VALUE" in capsys.readouterr().err
    assert main(["check-model", vb, "--set", "dynamics.muu=0.3"]) == 2
    assert "muu" in capsys.readouterr().err


def test_second_run_reuses_everything(ran: tuple[Path, str],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    tmp, _ = ran
    rc = main(["run", str(tmp / "studies" / "cli_tiny.toml"), "-o", str(tmp / "results"),
               "--no-report", "--quiet"])
    assert rc == 0
    assert "3 runs (0 executed, 3 reused, 0 failed)" in capsys.readouterr().out
    rc = main(["run", str(tmp / "studies" / "cli_tiny.toml"), "-o", str(tmp / "results"),
               "--no-report", "--quiet", "--fresh"])
    assert rc == 0
    assert "3 runs (3 executed, 0 reused, 0 failed)" in capsys.readouterr().out


@pytest.mark.parametrize("edit, expected", [
    (("duration = 12.0", "duration = 12.0\nspeed = 1.0"), "field 'speed': unknown key"),
    (('name = "clip"', 'name = "clipp"'), "field 'controller[0].name': unknown controller"),
    (('type = "circle"', 'type = "square"'), "field 'reference[0].type': unknown value"),
    (("duration = 12.0\n", ""), "field 'duration': is missing"),
    (("dt = 0.02", "dt = [0.02]"), "field 'dt': must be a number"),
])
def test_malformed_study_files_exit_2_with_file_and_field(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: tuple[str, str],
        expected: str) -> None:
    text = STUDY.format(robot=MODELS / "volksbot.toml").replace(*edit)
    path = tmp_path / "broken.toml"
    path.write_text(text)
    assert main(["run", str(path), "-o", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpguide run: error: ") and "broken.toml" in err and expected in err


def test_missing_study_file_and_results_folder(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "none")]) == 2
    assert "results folder not found" in capsys.readouterr().err
