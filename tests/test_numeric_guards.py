"""Guards where the numerics can run away, one test per defect.

Each test fails (hangs, returns NaN or raises a foreign exception) without its guard.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import qpguide
from qpguide.errors import (
    NonFiniteCommandError,
    NonFiniteInputError,
    QpguideError,
    SingularRobotError,
    SizeLimitError,
    SolverError,
)
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.lexqp.geometry import project_onto_polygon
from qpguide.robot.analysis import MAX_CONDITION, analyse, numeric_problems
from qpguide.robot.dynamics import MAX_SUBSTEPS, casadi_plant_step, dynamic_model, plant_substeps
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot, Wheel
from qpguide.sim.plants.motor_driven import MAX_TICKS_PER_STEP
from qpguide.sim.simulate import MAX_STEPS, step_count
from tests.factories import MODELS, paper_reference, volksbot


def _mecanum(gamma0: float) -> list[Wheel]:
    return [Wheel((0.2, 0.15), 90.0, gamma0, 0.05, 8.7),
            Wheel((-0.2, 0.15), 90.0, -45.0, 0.05, 8.7),
            Wheel((-0.2, -0.15), 90.0, 45.0, 0.05, 8.7),
            Wheel((0.2, -0.15), 90.0, -45.0, 0.05, 8.7)]


# --------------------------------------------------------------- substeps (friction 1e12)

def test_extreme_friction_is_a_clean_error() -> None:
    """coulomb_friction 1e12: refused at load or by the substep cap, never ~1e12 RK4 steps."""
    with pytest.raises(QpguideError):
        robot = load_robot(MODELS / "volksbot.toml",
                           overrides={"dynamics.wheel.coulomb_friction": 1e12})
        casadi_plant_step(dynamic_model(robot), robot.require_dynamics().lowlevel.period)


def test_substep_cap_names_the_time_constant() -> None:
    """In-range values (1 Hz loop, L / R = 1e-10 s) would need 2e10 substeps."""
    robot = load_robot(MODELS / "volksbot.toml", overrides={
        "dynamics.lowlevel.rate": 1.0, "dynamics.motor.inductance": 1e-7,
        "dynamics.motor.resistance": 1e3})
    model = dynamic_model(robot)
    with pytest.raises(SizeLimitError, match="MAX_SUBSTEPS.*inductance"):
        casadi_plant_step(model, 1.0)
    with pytest.raises(SizeLimitError, match="MAX_SUBSTEPS"):
        casadi_plant_step(model, 1e-3, substeps=MAX_SUBSTEPS + 1)
    assert plant_substeps(dynamic_model(volksbot()), 1e-3) <= MAX_SUBSTEPS


# --------------------------------------------------------------- conditioning (radius 5e-324)

def test_non_finite_jacobian_is_refused_before_any_svd() -> None:
    """The guard itself (Wheel now refuses radius 5e-324; J = M / 5e-324 is inf)."""
    r = volksbot()
    J = r.M / np.array([5e-324, 0.05, 0.05])[:, None]
    assert not np.all(np.isfinite(J))
    probs = numeric_problems(J, r.qdot_max)
    assert probs and "non-finite" in probs[0] and "wheel[0]" in probs[0]
    an = analyse(r.M, J, np.ones(3), r.qdot_max)
    assert an.singular and an.numeric
    # qdot_max = 5e-324: J / qdot_max overflows
    assert numeric_problems(r.J, np.array([5e-324, 8.7, 8.7]))


def test_tiny_radius_analysis_in_subprocess_does_not_hang() -> None:
    code = ("import numpy as np; from qpguide.robot.analysis import analyse; "
            "from tests.factories import volksbot; r = volksbot(); "
            "J = r.M / np.array([5e-324, 0.05, 0.05])[:, None]; "
            "a = analyse(r.M, J, np.ones(3), r.qdot_max); assert a.singular; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd=str(MODELS.parent))
    assert out.returncode == 0, out.stderr
    assert "ok" in out.stdout


def test_ill_conditioned_robot_is_refused_by_from_wheels() -> None:
    with pytest.raises(SingularRobotError, match="cond\\(J\\).*MAX_CONDITION"):
        Robot.from_wheels("x", _mecanum(89.999999))
    r = Robot.from_wheels("x", _mecanum(89.999999), analysis_only=True)
    assert r.singular and r.analysis.ill_conditioned
    assert not Robot.from_wheels("x", _mecanum(45.0)).singular
    assert MAX_CONDITION == 1e8


# --------------------------------------------------------------- ticks (rate 1e12)

def test_lowlevel_tick_cap() -> None:
    from qpguide.sim.plants import make_plant

    plant = make_plant("dynamic", volksbot(), lowlevel_rate=1e12)
    with pytest.raises(SizeLimitError, match="MAX_TICKS_PER_STEP"):
        plant.timing(0.01)
    plant = make_plant("dynamic", volksbot(), lowlevel_rate=1e5)
    with pytest.raises(SizeLimitError, match="lowlevel_rate"):
        plant.timing(0.5)
    assert plant.timing(0.01).ticks == 1000 <= MAX_TICKS_PER_STEP


def test_step_cap() -> None:
    with pytest.raises(SizeLimitError, match="MAX_STEPS"):
        step_count(1e300, 1e-300)
    with pytest.raises(SizeLimitError, match="MAX_STEPS"):
        step_count(float(MAX_STEPS), 0.5)
    assert step_count(10.0, 0.01) == 1000


def test_mpc_horizon_cap() -> None:
    with pytest.raises(SizeLimitError, match="MAX_HORIZON"):
        qpguide.make_controller("mpc", volksbot(), horizon=10**6)


# --------------------------------------------------------------- no NaN command

class _NaNLaw(GuidanceLaw):
    name = "nan-law"

    def command(self, t, pose, reference):  # type: ignore[no-untyped-def]
        return np.full(self.robot.n_wheels, math.nan)


def test_common_command_path_refuses_non_finite_output() -> None:
    law = _NaNLaw(volksbot())
    with pytest.raises(NonFiniteCommandError, match="nan-law.*qdot_max"):
        law.command(0.0, (0.0, 0.0, 0.0), paper_reference())
    assert issubclass(NonFiniteCommandError, NonFiniteInputError)


def test_tiny_speed_limit_gives_no_nan_command() -> None:
    """qdot_max at the smallest value the loaders accept, and 5e-324 through the guard."""
    wheels = [Wheel((0.25 * math.cos(math.radians(a)), 0.25 * math.sin(math.radians(a))), a,
                    0.0, 0.05, 1e-3 if k == 0 else 8.7)
              for k, a in enumerate((90.0, 210.0, 330.0))]
    robot = Robot.from_wheels("tiny", wheels)
    for name in ("sigma", "exact", "clip", "scale", "lexqp"):
        q = qpguide.make_controller(name, robot).command(0.0, (0.0, 0.0, 0.0), paper_reference())
        assert np.all(np.isfinite(q))
        assert np.all(np.abs(q) <= robot.qdot_max * (1 + 1e-9)), name


# --------------------------------------------------------------- solver setup

def test_osqp_setup_failure_is_a_solver_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """OSQP's own exception from setup (3 of 1531 random robots) leaves as a SolverError."""
    import osqp

    from qpguide.guidance.lexqp import osqp_

    def refuse(self: object, *a: object, **k: object) -> None:
        raise osqp.OSQPException(4)

    monkeypatch.setattr(osqp_.OsqpWorkspace, "__init__", refuse)
    with pytest.raises(SolverError, match="setting up solver 'osqp'.*OSQPException"):
        qpguide.make_controller("lexqp", volksbot())


def test_mpc_setup_failure_is_a_solver_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import osqp

    from qpguide.guidance.mpc.ltv import workspace

    def refuse(self: object, *a: object, **k: object) -> None:
        raise osqp.OSQPException(4)

    monkeypatch.setattr(workspace.QPWorkspace, "__init__", refuse)
    with pytest.raises(SolverError, match="mpc: setting up solver"):
        qpguide.make_controller("mpc", volksbot(), horizon=3, period=0.01)


def test_osqp_solve_exception_becomes_a_failure() -> None:
    from qpguide.guidance.lexqp.osqp_ import OsqpBackend

    b = OsqpBackend(np.eye(3), (0, 1))
    ws = b.level1_workspace

    def boom(*a: object, **k: object) -> None:
        raise RuntimeError("OSQPException 4")

    ws._solve = boom  # type: ignore[method-assign]
    x, status, _ = ws.solve(np.zeros(3), -np.ones(3), np.ones(3))
    assert x is None and "OSQPException" in status
    with pytest.raises(SolverError):
        b.level1(np.zeros(3), -np.ones(3), np.ones(3))


# --------------------------------------------------------------- far pose

def test_polygon_projection_far_target_is_finite_and_right() -> None:
    A, lo, hi = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [-1.0] * 3, [1.0] * 3
    assert project_onto_polygon(A, lo, hi, [1e200, 1e200], [0.0, 0.0]) == pytest.approx(
        (0.5, 0.5))
    assert project_onto_polygon(A, lo, hi, [1e300, -1e300], [0.0, 0.0]) == pytest.approx(
        (1.0, -1.0))
    assert project_onto_polygon(A, lo, hi, [3e7, 2e7], [0.0, 0.0]) == pytest.approx(
        project_onto_polygon(A, lo, hi, [3.0, 2.0], [0.0, 0.0]), abs=1e-9)


@pytest.mark.parametrize("name", ["sigma", "exact", "clip", "scale", "lexqp"])
def test_far_pose_finite_or_clean(name: str) -> None:
    law = qpguide.make_controller(name, volksbot())
    law.start_run(0.01)
    for far in (1e6, 1e200):
        try:
            q = law.command(0.0, (far, -far, 0.0), paper_reference())
        except QpguideError:
            continue
        assert np.all(np.isfinite(q)) and np.all(np.abs(q) <= 8.7 * (1 + 1e-9))


# --------------------------------------------------------------- check-model, big wheel

def test_check_model_big_wheel_is_fast() -> None:
    from qpguide.analysis.model_check import describe_model
    from qpguide.robot.loader import parse_robot
    from qpguide.schema import read_toml

    data = read_toml(MODELS / "volksbot.toml", ValueError)
    data["wheel"][0]["radius"] = 2.0  # the largest radius the loader accepts
    robot = parse_robot(data, "big-wheel")
    text = describe_model(robot)
    assert "pid" in text


def test_rise_time_capped() -> None:
    import control

    from qpguide.lowlevel.loop import rise_time

    slow = control.feedback(control.tf([1e-7], [1.0, -(1.0 - 1e-7)], 1e-3), 1)
    assert math.isnan(rise_time(slow))
