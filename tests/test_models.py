"""Model files: the shipped ones load, the invalid ones are refused with file and field named."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import qpguide
from qpguide.errors import ModelError, SingularRobotError
from qpguide.robot.contact import ContactParams
from tests.factories import INVALID, MODELS, volksbot

SHIPPED = ["volksbot", "volksbot_offset", "youbot", "robotino", "omni4", "omni6"]

# file -> (error type, text that must appear: the field, then the problem)
INVALID_CASES = {
    "unknown_key": (ModelError, ["wheel[2].radius", "radious"]),
    "extra_top_key": (ModelError, ["'manufacturer'", "unknown key"]),
    "missing_qdot_max": (ModelError, ["wheel[2].qdot_max", "missing"]),
    "missing_name": (ModelError, ["'name'", "missing"]),
    "wrong_type": (ModelError, ["wheel[1].radius", "must be a number"]),
    "negative_radius": (ModelError, ["wheel[2].radius", "> 0"]),
    "zero_qdot_max": (ModelError, ["wheel[0].qdot_max", "> 0"]),
    "two_wheels": (ModelError, ["'wheel'", "at least 3"]),
    "both_positions": (ModelError, ["wheel[0].position", "exactly one"]),
    "gamma_out_of_range": (ModelError, ["wheel[0].gamma_deg", "[-90, 90]"]),
    "bad_syntax": (ModelError, ["not valid TOML", "line 2"]),
    "conventional_wheels": (SingularRobotError, ["C.1 violated", "wheel[0]"]),
    "parallel_hubs": (SingularRobotError, ["C.2 violated", "rank(M) = 2"]),
}


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_models_load_and_are_regular(name: str) -> None:
    robot = qpguide.load_robot(MODELS / f"{name}.toml")
    assert robot.name == name
    assert not robot.singular
    assert robot.J.shape == (robot.n_wheels, 3)


def test_every_invalid_file_has_a_case() -> None:
    assert {p.stem for p in INVALID.glob("*.toml")} == set(INVALID_CASES)


@pytest.mark.parametrize("name", sorted(INVALID_CASES))
def test_invalid_models_are_refused_naming_file_and_field(name: str) -> None:
    err, needles = INVALID_CASES[name]
    path = INVALID / f"{name}.toml"
    with pytest.raises(err) as info:
        qpguide.load_robot(path)
    msg = str(info.value)
    assert str(path) in msg
    for needle in needles:
        assert needle in msg
    # The hierarchy subclasses the built-in, so `except ValueError` keeps working.
    assert isinstance(info.value, ValueError)


def test_missing_file_is_a_model_error() -> None:
    with pytest.raises(ModelError, match="file not found"):
        qpguide.load_robot(MODELS / "no_such_robot.toml")


@pytest.mark.parametrize("name", ["conventional_wheels", "parallel_hubs"])
def test_singular_robot_loads_for_analysis_only_and_is_refused_by_controllers(name: str) -> None:
    robot = qpguide.load_robot(INVALID / f"{name}.toml", analysis_only=True)
    assert robot.singular
    with pytest.raises(SingularRobotError, match="analysis only"):
        qpguide.make_controller("sigma", robot)


def test_check_model_cli_prints_the_analysis_and_flags_singular_robots() -> None:
    ok = subprocess.run([sys.executable, "-m", "qpguide", "check-model",
                         str(MODELS / "volksbot.toml")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "0.5023 m/s" in ok.stdout and "99.7 deg/s" in ok.stdout
    assert "C.2 rank(M) = 3" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "qpguide", "check-model",
                          str(INVALID / "parallel_hubs.toml")], capture_output=True, text=True)
    assert bad.returncode == 1
    assert "SINGULAR" in bad.stdout and "C.2 violated" in bad.stdout
    broken = subprocess.run([sys.executable, "-m", "qpguide", "check-model",
                             str(INVALID / "wrong_type.toml")], capture_output=True, text=True)
    assert broken.returncode == 2
    assert "wheel[1].radius" in broken.stderr


def test_a_robot_built_in_code_checks_its_contact_section_against_its_wheels() -> None:
    wheels = volksbot().wheels
    for ok in ((), (12,), (12, 16, 20)):
        qpguide.Robot.from_wheels("v", wheels, contact=ContactParams(rollers=ok))
    with pytest.raises(ModelError, match=r"x\.toml.*contact\.rollers.*2 numbers for 3 wheels"):
        qpguide.Robot.from_wheels("v", wheels, source="x.toml",
                                  contact=ContactParams(rollers=(12, 24)))
    mine = ContactParams(mjcf=Path("mine.xml"), wheel_joints=("a", "b"))
    with pytest.raises(ModelError, match=r"contact\.wheel_joints.*2 joints for 3 wheels"):
        qpguide.Robot.from_wheels("v", wheels, contact=mine)
    with pytest.raises(ModelError, match="must be a ContactParams"):
        qpguide.Robot.from_wheels("v", wheels, contact={"rollers": 12})  # type: ignore[arg-type]
