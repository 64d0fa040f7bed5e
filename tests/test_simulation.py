"""Kinematic plant, references, simulation and metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import qpguide
from qpguide import make_controller, simulate
from qpguide.metrics import compute_metrics, convergence_order, settling_time
from qpguide.references import PathHeadingReference
from qpguide.robot.kinematics import integrate_pose
from qpguide.sim.result import SimResult
from tests.factories import PAPER_POSE0, paper_reference, references, volksbot, youbot


@settings(max_examples=60, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1e-6, 1e-6) | st.floats(-3, 3),
       st.floats(-3, 3), st.floats(1e-4, 0.5))
def test_pose_integration_is_exact_for_a_held_body_twist(vx: float, vy: float, w: float,
                                                         phi0: float, dt: float) -> None:
    def f(t: float, s: np.ndarray) -> list[float]:
        c, sn = math.cos(s[2]), math.sin(s[2])
        return [c * vx - sn * vy, sn * vx + c * vy, w]

    ref = solve_ivp(f, (0.0, dt), [0.3, -0.2, phi0], rtol=1e-12, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(integrate_pose(0.3, -0.2, phi0, vx, vy, w, dt), ref,
                               rtol=0, atol=1e-11)


@settings(max_examples=40, deadline=None)
@given(references(), st.floats(0, 30))
def test_references_have_exact_derivatives(ref: PathHeadingReference, t: float) -> None:
    h = 1e-6
    s0, sp, sm = ref(t), ref(t + h), ref(t - h)
    rdot_fd = (np.array(sp.r) - np.array(sm.r)) / (2 * h)
    np.testing.assert_allclose(s0.rdot, rdot_fd, atol=1e-6)
    assert s0.phidot == pytest.approx((sp.phi - sm.phi) / (2 * h), abs=1e-6)
    acc, phiacc = ref.acceleration(t)
    acc_fd = (np.array(sp.rdot) - np.array(sm.rdot)) / (2 * h)
    np.testing.assert_allclose(acc, acc_fd, atol=1e-5)
    assert phiacc == pytest.approx((sp.phidot - sm.phidot) / (2 * h), abs=1e-6)


def test_feasibility_of_the_paper_reference_and_of_an_aggressive_one() -> None:
    robot = volksbot()
    rep = qpguide.check_feasibility(robot, paper_reference(), 30.0)
    # |rdot| max_j |Jl_j| / qdot_max = 0.2 * 20 / 8.7
    assert rep.position_load == pytest.approx(0.2 * 20 / 8.7, rel=1e-12)
    assert rep.heading_load == 0.0
    assert rep.feasible
    fast = qpguide.references.circle(1.0, 0.4, heading_rate=1.0)
    bad = qpguide.check_feasibility(robot, fast, 10.0)
    assert not bad.feasible
    assert bad.heading_load == pytest.approx(1.0 * 5.0 / 8.7, rel=1e-12)
    assert "VIOLATED" in bad.describe()


@pytest.mark.parametrize("name", ["unsaturated", "sigma", "exact", "scale", "clip"])
@pytest.mark.parametrize("make_robot", [volksbot, youbot])
def test_zero_initial_error_on_a_feasible_reference_stays_small(name: str, make_robot) -> None:  # type: ignore[no-untyped-def]
    robot = make_robot()
    ref = qpguide.references.circle(1.0, 0.2, heading=0.3, heading_rate=0.2)
    s = ref(0.0)
    res = simulate(robot, make_controller(name, robot), ref, (*s.r, s.phi), 10.0, 0.01)
    # Only the one-step discretisation of the feed-forward remains: O(dt^2) per step,
    # rejected by the feedback at rate Kr: |e| ~ dt * |rddot| / (2 Kr) ~ 1e-4 m.
    assert res.e_r.max() < 2e-4
    assert np.abs(res.e_phi).max() < 1e-12
    assert not res.saturated.any()


def test_result_shapes_and_npz_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    robot = youbot()
    res = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0, 1.0)
    assert res.t.shape == (101,)
    assert res.pose.shape == (101, 3)
    assert res.qdot_cmd.shape == (100, 4)
    assert res.weights.shape == (100, 4)
    assert res.task_names == ["rdot_d", "Kr e_r", "phidot_d", "Kphi e_phi"]
    assert res.meta["controller"] == "sigma" and res.meta["robot"] == "youbot"
    res.to_npz(tmp_path / "r.npz")
    back = SimResult.from_npz(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.pose, res.pose)
    np.testing.assert_array_equal(back.saturated, res.saturated)
    assert back.meta == res.meta and back.task_names == res.task_names


def test_simulate_refuses_bad_arguments() -> None:
    robot = volksbot()
    c = make_controller("sigma", robot)
    ref = paper_reference()
    with pytest.raises(qpguide.NonFiniteInputError):
        simulate(robot, c, ref, (0.0, math.nan, 0.0), 1.0)
    with pytest.raises(ValueError, match="whole number of steps"):
        simulate(robot, c, ref, (0.0, 0.0, 0.0), 1.005, 0.01)
    with pytest.raises(ValueError, match="plant"):
        simulate(robot, c, ref, (0.0, 0.0, 0.0), 1.0, plant="magic")
    with pytest.raises(ValueError, match="duration"):
        simulate(robot, c, ref, (0.0, 0.0, 0.0), -1.0)
    with pytest.raises(TypeError, match="only apply to plant='dynamic'"):
        simulate(robot, c, ref, (0.0, 0.0, 0.0), 1.0, lowlevel="pid")


def test_settling_time_and_order_definitions() -> None:
    t = np.arange(6) * 0.5
    assert settling_time(t, np.array([1.0, 0.5, 0.001, 0.2, 0.0, 0.0]), 0.01) == 2.0
    assert settling_time(t, np.zeros(6), 0.01) == 0.0
    assert math.isnan(settling_time(t, np.array([1.0, 0, 0, 0, 0, 1.0]), 0.01))
    assert convergence_order(1.0, 2.0) == "position"
    assert convergence_order(2.0, 1.0) == "heading"
    assert convergence_order(1.0, 1.0) == "tie"
    assert convergence_order(math.nan, 1.0) == "unsettled"


def test_metrics_of_a_saturating_run() -> None:
    robot = volksbot()
    res = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0, 30.0)
    m = compute_metrics(res)
    assert m.max_bound_ratio <= 1.0
    assert 0 < m.saturated_fraction < 1
    # IAE by the trapezoidal rule, checked against a direct sum.
    iae = float(np.sum((res.e_r[1:] + res.e_r[:-1]) / 2) * 0.01)
    assert m.iae_position == pytest.approx(iae, rel=1e-12)
    assert m.peak_e_r == pytest.approx(res.e_r.max())
    assert m.cmd_time_median > 0 and m.cmd_time_p99 >= m.cmd_time_median
