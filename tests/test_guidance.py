"""The closed-form guidance laws against an independent numpy formulation of the paper."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpguide
from qpguide import RefSample, make_controller, priority_saturation
from qpguide.errors import NonFiniteInputError
from qpguide.limits import limit_command, project_to_bound
from qpguide.references import Reference
from qpguide.robot.kinematics import rotation
from qpguide.robot.model import Robot
from qpguide.saturation import IDLE_TASK
from qpguide.tasks import wrap_angle
from tests.factories import poses, references, robots, volksbot

SATURATING = ["clip", "scale", "sigma", "exact", "lexqp"]
gains = st.floats(0.2, 5.0)


def paper_tasks(robot: Robot, pose: tuple[float, float, float], s: RefSample, kr: float,
                kphi: float, priority: str) -> list[np.ndarray]:
    """Eqs. (38)-(41) / (47)-(50) in numpy, with the rotation of eq. (26) explicit."""
    Rt = rotation(pose[2]).T
    e_r = np.array(s.r) - np.array(pose[:2])
    e_phi = wrap_angle(s.phi - pose[2])
    pos = [robot.Jl @ Rt @ np.array(s.rdot), robot.Jl @ Rt @ (kr * e_r)]
    head = [robot.Ja * s.phidot, robot.Ja * kphi * e_phi]
    return pos + head if priority == "position" else head + pos


@settings(max_examples=150, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(["position", "heading"]))
def test_every_saturating_law_keeps_the_wheel_bound(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    for name in SATURATING:
        q = make_controller(name, robot, priority=priority, kr=kr, kphi=kphi).command(t, pose, ref)
        # Exactly, not to a tolerance: before, rounding put sigma, exact and scale a few ulps
        # beyond the limit (1 + 4.4e-16 in the shipped studies).
        assert np.all(np.abs(q) <= robot.qdot_max), name


@settings(max_examples=150, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(["position", "heading"]))
def test_laws_match_the_paper_written_in_numpy(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    tasks = paper_tasks(robot, pose, ref(t), kr, kphi, priority)
    total = sum(tasks)
    kw = {"priority": priority, "kr": kr, "kphi": kphi}
    tol = {"rtol": 1e-10, "atol": 1e-10 * float(np.max(np.abs(total)) + 1)}

    sig = make_controller("sigma", robot, **kw)
    expected = priority_saturation(tasks, robot.qdot_max)
    np.testing.assert_allclose(sig.command(t, pose, ref), expected.qdot, **tol)
    # Reported weights: the law's factors, an idle task (below IDLE_TASK of the limit) 0.
    norms = np.max(np.abs(np.array(tasks) / robot.qdot_max), axis=1)
    np.testing.assert_allclose(sig.weights, np.where(norms < IDLE_TASK, 0.0, expected.weights),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(sig.capacities, expected.capacities, rtol=1e-9, atol=1e-9)
    assert sig.saturated == expected.saturated

    np.testing.assert_allclose(make_controller("unsaturated", robot, **kw).command(t, pose, ref),
                               total, **tol)
    np.testing.assert_allclose(make_controller("clip", robot, **kw).command(t, pose, ref),
                               np.clip(total, -robot.qdot_max, robot.qdot_max), **tol)
    load = float(np.max(np.abs(total) / robot.qdot_max))
    np.testing.assert_allclose(make_controller("scale", robot, **kw).command(t, pose, ref),
                               total / max(load, 1.0), **tol)


def test_matrix_gain_is_used_as_a_matrix() -> None:
    robot = volksbot()
    Kr = np.array([[1.0, 0.3], [0.3, 0.5]])
    ref = qpguide.references.constant_pose((0.05, -0.02), 0.0)
    pose = (0.0, 0.0, 0.4)
    q = make_controller("unsaturated", robot, kr=Kr).command(0.0, pose, ref)
    v_body = rotation(0.4).T @ (Kr @ np.array([0.05, -0.02]))
    np.testing.assert_allclose(q, robot.Jl @ v_body + robot.Ja * 2.0 * (-0.4), atol=1e-12)


@pytest.mark.parametrize("kr", [-1.0, 0.0, [[1.0, 2.0], [2.0, 1.0]], [[1.0, 0.1], [0.0, 1.0]],
                                [[1.0, 0.0, 0.0]], float("nan")])
def test_bad_position_gain_is_refused(kr: object) -> None:
    with pytest.raises(ValueError, match="kr"):
        make_controller("sigma", volksbot(), kr=kr)  # type: ignore[arg-type]


def test_bad_heading_gain_priority_name_and_option_are_refused() -> None:
    robot = volksbot()
    with pytest.raises(ValueError, match="kphi"):
        make_controller("sigma", robot, kphi=0.0)
    with pytest.raises(ValueError, match="priority"):
        make_controller("sigma", robot, priority="speed")
    with pytest.raises(ValueError, match="unknown controller 'sigmaa'"):
        make_controller("sigmaa", robot)
    with pytest.raises(TypeError, match="unknown option"):
        make_controller("sigma", robot, c_1=0.5)
    with pytest.raises(ValueError, match="c1"):
        make_controller("sigma", robot, c1=1.5)


@pytest.mark.parametrize("name", ["unsaturated", "clip", "scale", "sigma", "exact"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_pose_or_reference_is_refused(name: str, bad: float) -> None:
    robot = volksbot()
    c = make_controller(name, robot)
    ref = qpguide.references.circle()
    with pytest.raises(NonFiniteInputError, match="non-finite"):
        c.command(0.0, (0.0, bad, 0.0), ref)

    def broken(t: float) -> RefSample:
        return RefSample((0.0, 0.0), (bad, 0.0), 0.0, 0.0)

    with pytest.raises(NonFiniteInputError):
        c.command(0.0, (0.0, 0.0, 0.0), broken)
    with pytest.raises(NonFiniteInputError):
        c.command(bad, (0.0, 0.0, 0.0), ref)


@pytest.mark.parametrize("name", ["clip", "scale", "sigma", "exact", "lexqp", "mpc"])
@pytest.mark.parametrize("r", [(1e308, 0.0), (0.0, -1e308), (1e308, 1e308)])
def test_a_command_that_overflows_is_refused_not_returned_as_nan(
        name: str, r: tuple[float, float]) -> None:
    """Finite inputs whose command is not finite: an error naming them, not NaN wheel speeds.

    Before, sigma, exact, scale and clip returned NaN (``0 * inf`` in the weighting) and the
    wheel bound let it through.
    """
    robot = volksbot()
    opts = {"period": 0.01, "horizon": 5} if name == "mpc" else {}
    c = make_controller(name, robot, **opts)  # type: ignore[arg-type]
    ref = qpguide.references.constant_pose(r, 0.0)
    pose = (0.5, -0.25, math.pi / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qpguide.SolverFallbackWarning)
        with pytest.raises(NonFiniteInputError) as info:
            c.command(0.25, pose, ref)
    msg = str(info.value)
    assert "t = 0.25" in msg and f"pose = {pose}" in msg and "reference = " in msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_projection_onto_the_wheel_bound_refuses_a_non_finite_command(bad: float) -> None:
    """Before, ``project_to_bound`` returned NaN as it was (and infinity as NaN)."""
    qmax = np.array([10.0, 10.0, 10.0])
    with pytest.raises(NonFiniteInputError, match="not finite"):
        project_to_bound(np.array([1.0, bad, 30.0]), qmax)
    with pytest.raises(NonFiniteInputError, match="not finite"):
        limit_command(np.array([bad, 0.0, 0.0]), qmax, np.zeros(3), 0.01)


@pytest.mark.parametrize("kphi", [True, "abc", "2.0", None])
def test_heading_gain_is_validated_once_and_not_coerced(kphi: object) -> None:
    """``kphi`` goes to the task as given: ``True`` is not 1, a string is an OptionError."""
    with pytest.raises(qpguide.OptionError, match="kphi"):
        make_controller("sigma", volksbot(), kphi=kphi)  # type: ignore[arg-type]


def test_position_priority_zeroes_the_heading_while_saturated() -> None:
    robot = volksbot()
    c = make_controller("sigma", robot, priority="position")
    q = c.command(0.0, (-3.0, 0.0, 0.5), qpguide.references.constant_pose((0.0, 0.0), 0.0))
    assert c.saturated
    assert c.weights[2:] == (0.0, 0.0)
    assert c.capacities[2] == 0.0
    # No yaw rate: the command lies in span(Jl) (Ma is orthogonal to it on the Volksbot).
    xi = robot.J_pinv @ q
    assert abs(xi[2]) < 1e-12
    assert np.max(np.abs(q) / robot.qdot_max) == pytest.approx(1.0)


def test_registry_lists_the_core_laws() -> None:
    assert {"unsaturated", "clip", "scale", "sigma", "exact"} <= set(
        qpguide.available_controllers())
