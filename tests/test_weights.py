"""What each law reports as ``weights`` (docs/method.md section 8): range, meaning, continuity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

import qpguide
from qpguide import make_controller, simulate
from qpguide.guidance.base import TaskGuidance
from qpguide.guidance.exact import exact_weights
from qpguide.guidance.lexqp.controller import LEVEL_IDLE
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.saturation import IDLE_TASK, saturation_weights
from qpguide.tasks import wrap_angle
from tests.factories import paper_reference, poses, references, robots, volksbot

PRIORITIES = ["position", "heading"]
TASK_LAWS = ["unsaturated", "scale", "sigma", "exact"]
"""Laws whose weights are the factors of the tasks in the command."""


def _tasks(c: TaskGuidance, t: float, pose: tuple[float, float, float], ref: Reference
           ) -> np.ndarray:
    """The four tasks of ``c`` (priority order) in units of each wheel's limit, (4, N)."""
    return np.array(c.task_vectors(c.task_terms(t, pose, ref)), dtype=float)


def _in_unit_interval(w: float) -> bool:
    return 0.0 <= w <= 1.0


@settings(max_examples=150, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES))
def test_weights_lie_in_the_unit_interval_or_are_the_documented_idle_value(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str) -> None:
    for name in [*TASK_LAWS, "clip", "lexqp"]:
        c = make_controller(name, robot, priority=priority)
        c.start_run(0.01)
        c.command(t, pose, ref)
        w = c.weights
        if name == "clip":
            assert all(math.isnan(x) for x in w)
        elif name == "lexqp":
            assert len(w) == 2
            assert all(math.isnan(x) or _in_unit_interval(x) for x in w), w
        else:
            assert all(_in_unit_interval(x) for x in w), (name, w)
        if name in ("sigma", "exact"):
            assert all(0.0 <= x <= 1.0 for x in c.capacities), (name, c.capacities)


@settings(max_examples=150, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES),
       st.sampled_from(TASK_LAWS))
def test_task_weights_reproduce_the_command(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str, name: str) -> None:
    """``qdot = sum_h w_h qdot_h``: the weights are what the command is made of, idle tasks
    (below IDLE_TASK of the limit each, reported 0) aside."""
    c = make_controller(name, robot, priority=priority)
    assert isinstance(c, TaskGuidance)
    q = c.command(t, pose, ref)
    tasks = _tasks(c, t, pose, ref)
    norms = np.max(np.abs(tasks), axis=1)
    w = np.array(c.weights)
    idle = norms < IDLE_TASK
    if name in ("sigma", "exact"):
        assert np.all(w[idle] == 0.0)
    rebuilt = (w @ tasks) * robot.qdot_max
    scale = float(robot.qdot_max.max())
    np.testing.assert_allclose(q, rebuilt, rtol=0,
                               atol=(4 * IDLE_TASK + 1e-13 * (1 + norms.sum())) * scale)


@settings(max_examples=150, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES),
       st.sampled_from([1.0, 0.7]))
def test_reported_weights_are_the_laws_factors_where_a_task_is_not_idle(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str, c1: float) -> None:
    ex = make_controller("exact", robot, priority=priority, c1=c1)
    sig = make_controller("sigma", robot, priority=priority, c1=c1)
    ex.command(t, pose, ref)
    sig.command(t, pose, ref)
    tasks = _tasks(ex, t, pose, ref)
    norms = np.max(np.abs(tasks), axis=1)
    live = norms >= IDLE_TASK
    raw, _ = saturation_weights([float(x) for x in norms], c1)
    np.testing.assert_array_equal(np.array(sig.weights)[live], np.array(raw)[live])
    assert tuple(ex.weights) == exact_weights([list(v) for v in tasks], c1)[0]


def test_a_round_off_task_has_weight_zero_whatever_rounding_leaves() -> None:
    """On the paper's position_only start the heading error is ~4e-16 rad
    while Kr e_r takes the whole bound; the ratio test used to report 0 or 0.435 for
    Kphi e_phi from one step to the next. Now it is idle: weight 0 and capacity 0."""
    robot = volksbot()
    ref = paper_reference()
    pose = (-0.75, -0.8, 0.0)
    for name in ("exact", "sigma"):
        c = make_controller(name, robot, priority="position")
        seen = set()
        for e in (0.0, 1e-16, -2e-16, 4.3e-16, -4.7e-16, 3e-15):
            q = c.command(2.2, (pose[0], pose[1], e), ref)
            assert c.saturated
            if name == "exact":  # Kr e_r takes the whole bound (sigma books it all)
                assert np.max(np.abs(q)) == pytest.approx(8.7)
            assert c.weights[3] == 0.0 and c.capacities[3] == 0.0
            seen.add(c.weights)
        assert len({w[2:] for w in seen}) == 1


def test_exact_capacities_hide_no_rounding_residue_on_the_paper_run() -> None:
    robot = volksbot()
    res = simulate(robot, make_controller("exact", robot), paper_reference(),
                   (-1.0, -1.0, 0.0), 4.0, 0.01)
    assert np.all((res.capacities == 0.0) | (res.capacities >= IDLE_TASK))
    assert np.all((res.weights >= 0.0) & (res.weights <= 1.0))
    # Kphi e_phi is at round-off all along: never a weight, never a flicker.
    assert np.all(res.weights[:, 3] == 0.0)


@pytest.mark.parametrize("priority", PRIORITIES)
@pytest.mark.parametrize("pose0", [(-1.0, -1.0, math.pi / 2), (-1.0, -1.0, 0.0)])
def test_lexqp_weights_stay_fractions_on_the_paper_starts(
        priority: str, pose0: tuple[float, float, float]) -> None:
    """The heading level once went to -51.6 (position_only, position priority)
    and to 1.07; it is now a fraction in [0, 1], NaN when idle."""
    robot = volksbot()
    res = simulate(robot, make_controller("lexqp", robot, priority=priority),
                   paper_reference(), pose0, 6.0, 0.01)
    w = res.weights
    assert np.all(np.isnan(w) | ((w >= 0.0) & (w <= 1.0)))
    assert np.all(np.isnan(res.capacities))
    if pose0[2] != 0.0:  # both levels have work to do early on
        assert np.all(np.isfinite(w[:50]))


@pytest.mark.filterwarnings("ignore::qpguide.errors.SolverFallbackWarning")
@settings(max_examples=100, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES))
def test_lexqp_weight_is_the_clipped_fraction_achieved(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str) -> None:
    c = make_controller("lexqp", robot, priority=priority)
    assert isinstance(c, TaskGuidance)
    q = c.command(t, pose, ref)
    pffx, pffy, pfbx, pfby, wff, wfb, _, _ = c.task_terms(t, pose, ref)
    d_v = np.array([pffx + pfbx, pffy + pfby])
    d_w = wff + wfb
    xi = robot.J_pinv @ q
    Jn = robot.J / robot.qdot_max[:, None]
    w_v, w_w = c.weights if priority == "position" else c.weights[::-1]
    if np.max(np.abs(Jn[:, :2] @ d_v)) < LEVEL_IDLE:
        assert math.isnan(w_v)
    else:
        f = float(xi[:2] @ d_v / (d_v @ d_v))
        assert w_v == pytest.approx(min(1.0, max(0.0, f)), abs=1e-6 * (1 + abs(f)))
    if np.max(np.abs(Jn[:, 2] * d_w)) < LEVEL_IDLE:
        assert math.isnan(w_w)
    else:
        f = float(xi[2] / d_w)
        assert w_w == pytest.approx(min(1.0, max(0.0, f)), abs=1e-6 * (1 + abs(f)))


def _perturbed(pose: tuple[float, float, float], direction: tuple[float, float, float],
               h: float) -> tuple[float, float, float]:
    return (pose[0] + h * direction[0], pose[1] + h * direction[1], pose[2] + h * direction[2])


unit = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))


@settings(max_examples=200, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES),
       st.sampled_from(["sigma", "exact", "scale"]), unit)
@example(volksbot(), (1.0, 0.0, 0.0),  # e_phi = -pi + 1 ulp: a step of 1e-10 wraps it to +pi
         qpguide.references.circle(1.0, 0.0, heading=-3.1415926535897927), 0.0, "position",
         "sigma", (0.0, 0.0, 1.0))
def test_task_weights_are_continuous_away_from_the_switching_points(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str, name: str, direction: tuple[float, float, float]) -> None:
    """A change of 1e-10 in the pose changes no weight by more than 1e-4, unless the state
    is near a documented switch: a task near the idle threshold (or exactly 0); a heading
    error near +-pi, where the wrapped error e_phi changes sign (docs/method.md); or, for
    exact, a task with an entry near 0 (its sign decides whether a wheel at the bound
    blocks it)."""
    h = 1e-10
    e_phi = wrap_angle(ref(t).phi - pose[2])
    assume(abs(e_phi) < math.pi - 1e-6)
    c = make_controller(name, robot, priority=priority)
    assert isinstance(c, TaskGuidance)
    tasks = _tasks(c, t, pose, ref)
    norms = np.max(np.abs(tasks), axis=1)
    assume(not np.any((norms > 0.0) & (norms < 1e-3)))
    if name == "exact":
        live = tasks[norms > 0.0]
        assume(not np.any(np.abs(live) < 1e-3 * np.max(np.abs(live), axis=1, keepdims=True)))
    c.command(t, pose, ref)
    w0 = np.array(c.weights)
    q0 = c.command(t, pose, ref)
    q1 = c.command(t, _perturbed(pose, direction, h), ref)
    tasks1 = _tasks(c, t, _perturbed(pose, direction, h), ref)
    assume(np.array_equal(norms == 0.0, np.max(np.abs(tasks1), axis=1) == 0.0))
    w1 = np.array(c.weights)
    np.testing.assert_allclose(w1, w0, rtol=0, atol=1e-4)
    np.testing.assert_allclose(q1, q0, rtol=0, atol=1e-4 * float(robot.qdot_max.max()))


@settings(max_examples=60, deadline=None)
@given(poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES), unit)
# Just inside the switch at e_phi = pi (a heading error of exactly pi flips the turn under a
# perturbation of the heading, which the test leaves out).
@example(pose=(0.0, 0.0, 0.0), ref=qpguide.references.circle(1.0, 0.0, heading=math.pi - 2e-3),
         t=0.0, priority="position", direction=(0.0, 0.0, -1.0))
def test_lexqp_weights_are_continuous_away_from_idle_levels(
        pose: tuple[float, float, float], ref: Reference, t: float, priority: str,
        direction: tuple[float, float, float]) -> None:
    """The QP's solution moves little for a small change of state, and so does the
    clipped fraction; solver tolerance (~1e-7 of the limit) bounds how little. Away from a
    heading error of +-pi, where the wrapped error e_phi changes sign and the law turns the
    other way (docs/method.md)."""
    robot = volksbot()
    h = 1e-6
    assume(abs(wrap_angle(ref(t).phi - pose[2])) < math.pi - 1e-3)
    c = make_controller("lexqp", robot, priority=priority)
    assert isinstance(c, TaskGuidance)
    pffx, pffy, pfbx, pfby, wff, wfb, _, _ = c.task_terms(t, pose, ref)
    Jn = robot.J / robot.qdot_max[:, None]
    assume(np.max(np.abs(Jn[:, :2] @ [pffx + pfbx, pffy + pfby])) > 1e-2)
    assume(abs(wff + wfb) * np.max(np.abs(Jn[:, 2])) > 1e-2)
    c.command(t, pose, ref)
    w0 = np.array(c.weights)
    c.reset()
    c.command(t, _perturbed(pose, direction, h), ref)
    np.testing.assert_allclose(np.array(c.weights), w0, rtol=0, atol=1e-3)


def test_mpc_reports_no_weights() -> None:
    robot = volksbot()
    c = make_controller("mpc", robot, horizon=5)
    c.start_run(0.1)
    c.command(0.0, (-1.0, -1.0, 0.5), qpguide.references.constant_pose((0.0, 0.0), 0.0))
    assert all(math.isnan(x) for x in c.weights)
    assert all(math.isnan(x) for x in c.capacities)
