"""Kinematics: docs/method.md test vectors, the rolling constraint, Lemma 1 and the speed limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpguide
from qpguide.robot.analysis import top_speed
from qpguide.robot.kinematics import rotation
from qpguide.robot.model import Robot, Wheel
from tests.factories import MODELS, robots, volksbot, youbot


def test_volksbot_rows_of_M_are_the_paper_test_vector() -> None:
    robot = volksbot()
    L = 0.25
    expected = np.array([[math.sin(th), -math.cos(th), -L]
                         for th in np.radians([90.0, 210.0, 330.0])])
    np.testing.assert_allclose(robot.M, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(robot.Ml, expected[:, :2], atol=1e-15)
    np.testing.assert_allclose(robot.Ma, expected[:, 2:], atol=1e-15)
    np.testing.assert_allclose(robot.J, expected / 0.05, atol=1e-13)
    np.testing.assert_array_equal(robot.qdot_max, [8.7, 8.7, 8.7])
    assert robot.n_wheels == 3


def test_youbot_is_the_textbook_mecanum_matrix() -> None:
    robot = youbot()
    lx, ly = 0.47 / 2, 0.30 / 2
    s = lx + ly
    expected = np.array([[1, -1, -s], [1, 1, s], [1, 1, -s], [1, -1, s]], dtype=float)
    np.testing.assert_allclose(0.0475 * robot.J, expected, rtol=0, atol=1e-14)


def test_volksbot_speed_limits_are_the_papers() -> None:
    a = volksbot().analysis
    assert a.top_speed_best == pytest.approx(8.7 * 0.05 * 2 / math.sqrt(3), rel=1e-12)
    assert round(a.top_speed_best, 3) == 0.502
    assert a.top_yaw_rate == pytest.approx(1.74, rel=1e-12)
    assert round(math.degrees(a.top_yaw_rate), 1) == 99.7
    # Reachable in every direction: along a wheel's rim direction only that wheel's
    # limit binds at rho * qdot_max.
    assert a.top_speed_isotropic == pytest.approx(8.7 * 0.05, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(robots(), st.floats(-1, 1), st.floats(-1, 1), st.floats(-2, 2))
def test_J_satisfies_the_rolling_constraint(robot: Robot, vx: float, vy: float, w: float) -> None:
    """rho cos(gamma) qdot_h = -n_gh . v_h with v_h = v_c + w k x b_h, eqs. (5)-(7)."""
    qdot = robot.J @ np.array([vx, vy, w])
    for h, wh in enumerate(robot.wheels):
        b = np.array(wh.position)
        v_hub = np.array([vx, vy]) + w * np.array([-b[1], b[0]])
        n_h = np.array([math.cos(wh.hub_axis), math.sin(wh.hub_axis)])
        n_gh = rotation(math.pi / 2 + wh.gamma) @ n_h
        u_h = np.array([n_h[1], -n_h[0]])  # n_h x k
        assert n_gh @ u_h == pytest.approx(-math.cos(wh.gamma), abs=1e-12)
        lhs = wh.radius * math.cos(wh.gamma) * qdot[h]
        assert lhs == pytest.approx(-(n_gh @ v_hub), abs=1e-10)


@settings(max_examples=40, deadline=None)
@given(robots())
def test_speed_limits_agree_with_a_dense_direction_grid(robot: Robot) -> None:
    a = robot.analysis
    th = np.linspace(-math.pi, math.pi, 20001)
    v = top_speed(robot.Jl, robot.qdot_max, th)
    # The exact candidates can only beat (or match) a grid, and are attained...
    assert a.top_speed_best >= v.max() * (1 - 1e-12)
    assert top_speed(robot.Jl, robot.qdot_max, a.best_direction)[0] == pytest.approx(
        a.top_speed_best, rel=1e-12)
    # ... and locally optimal on a fine grid about the best direction (sharp vertices of
    # an elongated polygon are where a coarse grid falls short).
    fine = a.best_direction + np.linspace(-1e-3, 1e-3, 2001)
    assert top_speed(robot.Jl, robot.qdot_max, fine).max() <= a.top_speed_best * (1 + 1e-12)
    assert a.top_speed_isotropic == pytest.approx(v.min(), rel=1e-6)
    # At the reported best speed and direction, some wheel is exactly at its limit.
    d = np.array([math.cos(a.best_direction), math.sin(a.best_direction), 0.0])
    load = np.abs(robot.J @ (a.top_speed_best * d)) / robot.qdot_max
    assert load.max() == pytest.approx(1.0, rel=1e-12)
    load_w = np.abs(robot.Ja * a.top_yaw_rate) / robot.qdot_max
    assert load_w.max() == pytest.approx(1.0, rel=1e-12)


def test_offset_reference_point_breaks_the_orthogonality_assumption() -> None:
    assert volksbot().analysis.ma_orthogonal
    off = qpguide.load_robot(MODELS / "volksbot_offset.toml")
    assert not off.singular
    assert not off.analysis.ma_orthogonal
    assert off.analysis.ma_projection_M > 0.1


@pytest.mark.parametrize("name", ["youbot", "omni4", "omni6", "robotino"])
def test_symmetric_layouts_keep_ma_orthogonal(name: str) -> None:
    assert qpguide.load_robot(MODELS / f"{name}.toml").analysis.ma_orthogonal


def _wheel(angle_deg: float, hub_deg: float, gamma: float = 0.0) -> Wheel:
    a = math.radians(angle_deg)
    return Wheel((0.2 * math.cos(a), 0.2 * math.sin(a)), hub_deg, gamma, 0.05, 10.0)


def test_rank_deficiency_when_all_wheel_lines_meet_in_one_point() -> None:
    # Omni wheels whose free-roller lines all pass through the centre: hub axes tangent,
    # so b_h . u_gh = 0 for every wheel and no yaw rate reaches the wheels.
    wheels = [_wheel(a, a + 90.0) for a in (0.0, 120.0, 240.0)]
    with pytest.raises(qpguide.SingularRobotError, match="C.2"):
        Robot.from_wheels("spokes", wheels)
    r = Robot.from_wheels("spokes", wheels, analysis_only=True)
    assert r.analysis.rank == 2
    assert math.isinf(r.analysis.condition_number)


def test_n_wheel_robot_pinv_recovers_twist_in_range() -> None:
    robot = qpguide.load_robot(MODELS / "omni6.toml")
    xi = np.array([0.3, -0.2, 0.7])
    np.testing.assert_allclose(robot.twist_from_wheel_speeds(robot.J @ xi), xi, atol=1e-12)
