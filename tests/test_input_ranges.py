"""Implausible inputs are refused naming file, field and range; no CLI traceback."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from qpguide.cli import main
from qpguide.errors import ModelError, StudyError
from qpguide.robot.loader import load_robot
from qpguide.studies.schema import load_study
from tests.factories import MODELS, STUDIES

VOLKSBOT = (MODELS / "volksbot.toml").read_text(encoding="utf-8")


def _model(tmp_path: Path, old: str, new: str, name: str = "m.toml") -> Path:
    assert old in VOLKSBOT
    p = tmp_path / name
    p.write_text(VOLKSBOT.replace(old, new, 1), encoding="utf-8")
    return p


def _study_text() -> str:
    text = (STUDIES / "montecarlo.toml").read_text(encoding="utf-8")
    return text.replace('"../models/', f'"{MODELS}/').replace("count = 100", "count = 2")


def _study(tmp_path: Path, old: str = "", new: str = "", name: str = "s.toml") -> Path:
    text = _study_text()
    if old:
        assert old in text
        text = text.replace(old, new, 1)
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _refused(path: Path, needles: list[str], error: type[Exception] = ModelError) -> str:
    with pytest.raises(error) as info:
        if error is StudyError:
            load_study(path)
        else:
            load_robot(path, analysis_only=True)
    msg = str(info.value)
    assert str(path) in msg
    for needle in needles:
        assert needle in msg, msg
    return msg


def test_tiny_wheel_radius(tmp_path: Path) -> None:
    p = _model(tmp_path, "radius = 0.05", "radius = 5e-324")
    _refused(p, ["field 'wheel[0].radius'", "5e-324 m is outside 0.001..2 m", "fix:"])


def test_tiny_wheel_speed_limit(tmp_path: Path) -> None:
    p = _model(tmp_path, "qdot_max = 8.7", "qdot_max = 5e-324")
    _refused(p, ["field 'wheel[0].qdot_max'", "outside 0.001..10000 rad/s"])


@pytest.mark.parametrize("key, line", [
    ("wheel.coulomb_friction", "coulomb_friction = 0.04"),
    ("wheel.viscous_friction", "viscous_friction = 2.0e-3"),
    ("motor.torque_constant", "torque_constant = 0.0302"),
])
def test_huge_friction_and_motor_constants(tmp_path: Path, key: str, line: str) -> None:
    p = _model(tmp_path, line, line.split("=")[0] + "= 1e12")
    _refused(p, [f"field 'dynamics.{key}'", "is outside"])


def test_huge_lowlevel_rate(tmp_path: Path) -> None:
    p = _model(tmp_path, "rate = 1000.0", "rate = 1e12")
    _refused(p, ["field 'dynamics.lowlevel.rate'", "outside 1..100000 Hz"])


def test_tiny_dt_would_need_terabytes(tmp_path: Path) -> None:
    p = _study(tmp_path, "dt = 0.01", "dt = 1e-12")
    _refused(p, ["field 'dt'", "is outside"], StudyError)
    # within the range of dt, but too many steps
    p = _study(tmp_path, "duration = 30.0", "duration = 100000.0", name="long.toml")
    _refused(p, ["field 'dt'", "more than 1000000"], StudyError)


def test_boolean_plant_option_given_as_string(tmp_path: Path) -> None:
    p = _study(tmp_path, 'plants = ["kinematic"]',
               'plants = [{ plant = "dynamic", lowlevel = "pid", compiled = "no" }]')
    _refused(p, ["plants[0].compiled", "true or false"], StudyError)


def test_boolean_controller_option_given_as_string(tmp_path: Path) -> None:
    p = _study(tmp_path, "options = { decoupled = true }", 'options = { decoupled = "no" }')
    _refused(p, ["options.decoupled", "true or false"], StudyError)


def test_non_utf8_model_and_study(tmp_path: Path) -> None:
    p = tmp_path / "latin1.toml"
    p.write_bytes(VOLKSBOT.replace("Fraunhofer", "Fraunh\xf6fer").encode("latin-1"))
    _refused(p, ["not UTF-8"])
    s = tmp_path / "latin1_study.toml"
    s.write_bytes(_study_text().replace("Counts", "Z\xe4hlt").encode("latin-1"))
    _refused(s, ["not UTF-8"], StudyError)


def test_integer_beyond_float_range(tmp_path: Path) -> None:
    p = _model(tmp_path, "mass = 8.0", "mass = 1" + "0" * 400)
    _refused(p, ["field 'dynamics.mass'", "64-bit"])
    p = _model(tmp_path, "mass = 8.0", f"mass = {2**63 - 1}", name="big.toml")
    _refused(p, ["field 'dynamics.mass'", "is outside"])


def test_deep_nesting(tmp_path: Path) -> None:
    for depth in (40, 5000):
        p = tmp_path / f"deep{depth}.toml"
        p.write_text(f'name = {"[" * depth}1{"]" * depth}\n', encoding="utf-8")
        _refused(p, ["nested"])


def test_cli_output_naming_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "results.txt"
    target.write_text("not a folder")
    assert main(["run", str(_study(tmp_path)), "-o", str(target), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpguide run: error: ") and str(target) in err
    assert "Traceback" not in err
    # a file in the way of a parent folder
    assert main(["run", str(_study(tmp_path)), "-o", str(target / "sub"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(target) in err and "Traceback" not in err


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root ignores file permissions")
def test_cli_read_only_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["run", str(_study(tmp_path)), "-o", str(ro / "out"), "--quiet"]) == 2
    finally:
        ro.chmod(0o700)
    err = capsys.readouterr().err
    assert str(ro) in err and "not writable" in err and "Traceback" not in err


def test_cli_os_error_is_one_clean_line(monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    import qpguide.cli.check_model as cm

    def boom(*_: object) -> int:
        raise PermissionError(13, "Permission denied", "/some/folder/file")

    monkeypatch.setattr(cm, "check_model", boom)
    assert main(["check-model", str(MODELS / "volksbot.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/some/folder/file" in err and "Permission denied" in err


def _raise_internal(*_: object) -> int:
    raise ZeroDivisionError("float division by zero")


def test_internal_error_exits_1_with_one_line(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import qpguide.cli.check_model as cm

    monkeypatch.delenv("QPGUIDE_DEBUG", raising=False)
    monkeypatch.setattr(cm, "check_model", _raise_internal)
    assert main(["check-model", str(MODELS / "volksbot.toml")]) == 1
    err = capsys.readouterr().err
    assert err == ("qpguide: internal error: ZeroDivisionError: float division by zero (run "
                   "with --debug for the traceback)\n")


def test_debug_flag_and_env_show_the_traceback(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    import qpguide.cli.check_model as cm

    monkeypatch.delenv("QPGUIDE_DEBUG", raising=False)
    monkeypatch.setattr(cm, "check_model", _raise_internal)
    assert main(["--debug", "check-model", str(MODELS / "volksbot.toml")]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "_raise_internal" in err
    monkeypatch.setenv("QPGUIDE_DEBUG", "1")
    assert main(["check-model", str(MODELS / "volksbot.toml")]) == 1
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_input_error_names_the_model_file_in_the_cli(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    p = _model(tmp_path, "radius = 0.05", "radius = 5e-324")
    assert main(["check-model", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpguide check-model: error: ") and str(p) in err
    assert "Traceback" not in err


def test_shipped_models_and_studies_still_load() -> None:
    for f in sorted(MODELS.glob("*.toml")):
        load_robot(f, analysis_only=True)
    for f in sorted(STUDIES.glob("*.toml")):
        load_study(f)


def test_a_pid_design_that_fails_at_simulate_time_names_the_model_file() -> None:
    from qpguide import load_robot, make_controller, simulate
    from qpguide.errors import OptionError
    from qpguide.references import circle

    robot = load_robot(MODELS / "volksbot.toml")
    law = make_controller("sigma", robot, priority="position")
    with pytest.raises(OptionError, match=r"volksbot\.toml: design_pid: no PI reaches"):
        simulate(robot, law, circle(radius=1.0, speed=0.2), (-1.0, -1.0, 1.57), 0.05, 0.01,
                 plant="dynamic", lowlevel="pid", lowlevel_options={"bandwidth": 5000.0})


@pytest.mark.parametrize("key", ["refine", "curvature", "shortcut"])
def test_mpc_solver_switches_are_booleans(key: str) -> None:
    from qpguide import load_robot, make_controller
    from qpguide.errors import OptionError
    from qpguide.references import circle

    robot = load_robot(MODELS / "volksbot.toml")
    with pytest.raises(OptionError, match=rf"solver_options\.{key}.*true or false"):
        law = make_controller("mpc", robot, horizon=3, period=0.01, solver_options={key: "no"})
        law.command(0.0, (-1.0, -1.0, 1.57), circle(radius=1.0, speed=0.2))
