"""Every command prints its help and exits 0: the bench and each verb of ``qpguide``."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from qpguide import bench
from qpguide.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _verbs() -> list[str]:
    """The verbs of the ``qpguide`` parser, read from its sub-parsers."""
    actions = [a for a in build_parser()._actions
               if isinstance(a, argparse._SubParsersAction)]
    assert len(actions) == 1
    return sorted(actions[0].choices)


def test_the_parser_has_the_documented_verbs() -> None:
    assert {"check-model", "run", "tune", "report", "bench"} <= set(_verbs())


@pytest.mark.parametrize("verb", _verbs())
def test_every_verb_prints_its_help(verb: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([verb, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: qpguide {verb} ")


def test_bench_help_lists_every_section(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        bench.main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m qpguide.bench ")
    for name in bench.SECTIONS:
        assert name in out
    assert "--quick" in out


def test_python_m_qpguide_bench_help_exits_0() -> None:
    done = subprocess.run([sys.executable, "-m", "qpguide.bench", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "SECTION" in done.stdout and done.stderr == ""


@pytest.mark.parametrize("argv", [["nosuch"], ["nosuch", "--quick"], ["--quick", "nosuch"]])
def test_bench_refuses_an_unknown_section_before_running_any(
        argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert bench.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "unknown section(s) nosuch" in captured.err
    assert "--quick" not in captured.err


def test_bench_rejects_an_unknown_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        bench.main(["--quik"])
    assert exit_.value.code == 2
    assert "--quik" in capsys.readouterr().err
