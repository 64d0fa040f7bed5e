"""``qpguide run`` and ``qpguide report`` end to end, in process."""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qpguide.cli import main
from tests.factories import (
    MODELS,
    PAPER_CIRCLE,
    ROOT,
    TOLERANCES,
    laws,
    read_csv,
    study_preamble,
)


def cli_study(robot: str | Path) -> str:
    """Two laws on the paper's circle from its start, 12 s, through the command line."""
    return (study_preamble("cli_tiny", "a tiny study through the command line", duration=12.0,
                           priorities=None, robot=robot)
            + TOLERANCES + laws("clip", "sigma") + PAPER_CIRCLE)


@pytest.fixture(scope="module")
def ran(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    tmp = tmp_path_factory.mktemp("cli")
    models = tmp / "models"
    models.mkdir()
    (models / "volksbot.toml").write_bytes((MODELS / "volksbot.toml").read_bytes())
    studies = tmp / "studies"
    studies.mkdir()
    # a path relative to the study file
    (studies / "cli_tiny.toml").write_text(cli_study("../models/volksbot.toml"))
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
    # summary (+ contents), robot, scenario x 4, tables, findings, the conservatism step
    # of the sigma run, appendix A-C: one outline entry per part
    assert "Study 'cli_tiny': summary" in reader.pages[0].extract_text()
    titles = [o.title for o in reader.outline]
    assert titles[:3] == ["Summary", "Contents", "Robot 'volksbot': geometry, Lemma 1, "
                                                 "feasible twists"]
    assert titles[-3:] == ["Appendix A: the study as run", "Appendix B: robot models",
                           "Appendix C: provenance"]
    assert len(reader.pages) >= 1 + 1 + 4 + 1 + 1 + 1 + 3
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
    text = cli_study(MODELS / "volksbot.toml").replace(*edit)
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


# ---------------------------------------------------------------- what a user sees

def test_version_and_python_m(capsys: pytest.CaptureFixture[str]) -> None:
    from qpguide.version import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"qpguide {__version__}"
    out = subprocess.run([sys.executable, "-m", "qpguide", "--version"], capture_output=True,
                         text=True, check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip() == f"qpguide {__version__}"


@pytest.mark.parametrize("verb", ["check-model", "run", "report", "bench"])
def test_every_option_has_a_help_text_for_users(verb: str) -> None:
    from qpguide.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    p = sub.choices[verb]
    assert p.description and "`" not in p.description
    for action in p._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{verb} {action.option_strings or action.dest}: no help text"
        assert "`" not in action.help and "TODO" not in action.help
    text = p.format_help()
    if verb == "run":
        from qpguide.util.provenance import usable_cores

        assert f"(default: {usable_cores()}, the CPU cores" in text
        assert "--executor" in text and "Dask" in text


def test_jobs_defaults_to_the_usable_cores_and_refuses_zero(
        capsys: pytest.CaptureFixture[str]) -> None:
    from qpguide.cli import build_parser

    args = build_parser().parse_args(["run", "x.toml"])
    assert args.jobs == (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                         else os.cpu_count())
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "x.toml", "--jobs", "0"])
    assert "must be 1 or more" in capsys.readouterr().err


def test_progress_lines_when_stderr_is_not_a_terminal(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from qpguide.studies import runner

    monkeypatch.setattr(runner, "PROGRESS_INTERVAL", 0.05)
    path = tmp_path / "p.toml"
    path.write_text(cli_study(MODELS / "volksbot.toml").replace(
        "dt = 0.02", "dt = 0.005"))
    assert main(["run", str(path), "-o", str(tmp_path / "r"), "--no-report",
                 "--jobs", "1"]) == 0
    err = capsys.readouterr().err.splitlines()
    lines = [x for x in err if x.startswith("cli_tiny: ")]
    assert len(lines) >= 2, err
    assert lines[-1].startswith("cli_tiny: 3/3 runs done (0 failed, 0 reused) in ")
    assert any("left" in x or "not known yet" in x for x in lines[:-1])
    assert main(["run", str(path), "-o", str(tmp_path / "q"), "--no-report", "--jobs", "1",
                 "--quiet"]) == 0
    assert "runs done" not in capsys.readouterr().err


def _singular_copy(tmp_path: Path) -> Path:
    text = (MODELS / "volksbot.toml").read_text()
    text = text.replace("polar_position = [0.25, 210.0]", "polar_position = [0.25, 90.0]")
    text = text.replace("hub_axis_deg = 210.0", "hub_axis_deg = 90.0")  # wheel 2 = wheel 1
    p = tmp_path / "twins.toml"
    p.write_text(text)
    return p


def test_check_model_of_a_singular_model_states_the_cause_once(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-model", str(_singular_copy(tmp_path))]) == 1
    out = capsys.readouterr().out
    # wheels numbered 1..N, as in every other output
    assert out.count("wheels 1 and 2 push along the same line") == 1
    assert out.count("SINGULAR") == 1 and out.count("rank(M) = 2:") == 1
    assert "not all parallel" not in out and "Move wheel 2" in out
    gamma = (MODELS / "volksbot.toml").read_text().replace("gamma_deg = 0.0",
                                                           "gamma_deg = 90.0", 1)
    (tmp_path / "g.toml").write_text(gamma)
    assert main(["check-model", str(tmp_path / "g.toml")]) == 1
    out = capsys.readouterr().out
    assert "J (qdot" not in out  # it divides by cos(gamma) = 0
    assert "e+1" not in out and "e17" not in out
    assert all(len(x) < 40 or max(abs(float(v)) for v in x.strip(" []").split(",")) < 1e3
               for x in out.splitlines() if x.startswith("  [") and "," in x and "b =" not in x)
    assert out.count("C.1 violated: gamma = 90 deg, so cos(gamma) = 0") == 1
    assert "with gamma = 0 on that wheel the model is regular" in out
    assert "Move a wheel" not in out


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True,
                         text=True).stdout
    return [int(x) for x in out.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and ps")
def test_a_killed_run_leaves_no_worker_processes(tmp_path: Path) -> None:
    # MuJoCo runs of 1000 s, half a minute or more of work each: a worker that outlived its
    # parent would still be running its first run when the wait after the kill ends
    path = tmp_path / "long.toml"
    path.write_text(cli_study(MODELS / "volksbot.toml").replace(
        "duration = 12.0", 'duration = 1000.0\nplants = ["mujoco"]'))
    armed = tmp_path / "armed"
    armed.mkdir()
    # the workers mark themselves once armed: a worker killed while still importing (seconds
    # on a loaded machine) ends only when its initializer runs, so kill after that
    launch = "import sys\nfrom tests.armed_workers import main\nsys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", launch, "run", str(path), "-o",
                             str(tmp_path / "r"), "--jobs", "2", "--no-report", "--quiet"],
                            env={**os.environ, "PYTHONPATH": str(ROOT),
                                 "QPGUIDE_TEST_ARMED": str(armed)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while time.monotonic() < deadline and proc.poll() is None and len(workers) < 2:
        time.sleep(0.2)
        marked = {int(p.name) for p in armed.iterdir()}
        workers = [c for c in _children(proc.pid) if c in marked]
    assert len(workers) >= 2, "the workers did not start"
    everyone = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # armed workers get SIGTERM from the kernel at once; the wait is far shorter than a run
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in everyone):
        time.sleep(0.1)
    assert not [p for p in everyone if _alive(p)], "orphaned worker processes"
