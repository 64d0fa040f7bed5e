"""``mpc`` with ``decoupled=True``: a task's part of the twist is only what it asks, scaled.

The setup of ``studies/paper_fig4.toml`` on the kinematic plant (Volksbot, circle of radius
1 m at 0.2 m/s, constant heading 0, Kr = Kphi = 2, dt = 0.01 s), shortened to 10 s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import qpguide
from qpguide import make_controller, simulate
from qpguide.errors import OptionError
from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.discretisation import rollout
from qpguide.metrics import compute_metrics
from qpguide.sim.result import SimResult
from tests.factories import PAPER_POSE0, paper_reference, volksbot

POSITION_ONLY = (-1.0, -1.0, 0.0)
"""The ``position_only`` start: the heading on its reference, only the position disturbed."""

DURATION = 10.0
TOL = 0.01  # the study's settling tolerances [m], [rad]


def run(law: str, priority: str, pose0: tuple[float, float, float],
        duration: float = DURATION, reference: object = None, **options: object) -> SimResult:
    robot = volksbot()
    c = make_controller(law, robot, priority=priority, **options)  # type: ignore[arg-type]
    ref = paper_reference() if reference is None else reference
    return simulate(robot, c, ref, pose0, duration, 0.01)  # type: ignore[arg-type]


def within_bound(res: SimResult) -> bool:
    return bool(np.all(np.abs(res.qdot_cmd) <= res.qdot_max))


@pytest.mark.parametrize("mode", ["weighted", "lexicographic"])
def test_position_priority_leaves_an_undisturbed_heading_undisturbed(mode: str) -> None:
    """Without the option the MPC turns the heading by 0.87-0.89 rad here."""
    res = run("mpc", "position", POSITION_ONLY, priority_mode=mode, decoupled=True)
    assert np.max(np.abs(res.e_phi)) < 1e-9
    assert within_bound(res)
    assert compute_metrics(res, TOL, TOL).settle_position < DURATION


def test_heading_priority_leaves_an_undisturbed_position_undisturbed() -> None:
    """A heading-only disturbance, reference at rest: the position task asks for nothing.

    (On the moving circle no law keeps ``e_r`` at 1e-9: the body velocity is held over the
    step while the robot turns, which moves the robot off the path by ``|v| w dt^2 / 2``.)
    """
    ref = qpguide.references.constant_pose((0.5, -0.3), heading=0.0)
    res = run("mpc", "heading", (0.5, -0.3, 2.5), 6.0, ref, decoupled=True)
    assert np.max(res.e_r) < 1e-9
    assert within_bound(res)
    assert abs(res.e_phi[-1]) < 1e-3


@pytest.mark.parametrize("priority", ["position", "heading"])
def test_the_high_priority_task_against_exact_on_the_paper_start(priority: str) -> None:
    """Heading priority: the heading settles no later than under ``exact`` (the same time:
    with the yaw rate confined to ``[0, wbar]`` the best is ``exact``'s saturated turn).
    Position priority: the position error's integral is below ``exact``'s, but it settles
    0.24 s later (6.21 s against 5.97 s, measured): the MPC minimises a quadratic cost
    over 2 s, not the time to 0.01 m, and may turn the robot only towards its reference
    heading, so it cannot undo the early turn that speeds it up at first."""
    dec = compute_metrics(run("mpc", priority, PAPER_POSE0, decoupled=True), TOL, TOL)
    ex = compute_metrics(run("exact", priority, PAPER_POSE0), TOL, TOL)
    if priority == "heading":
        assert dec.settle_heading <= ex.settle_heading
        assert dec.max_bound_ratio <= 1.0
    else:
        assert dec.iae_position < ex.iae_position
        assert dec.settle_position <= ex.settle_position + 0.3
        assert dec.max_bound_ratio <= 1.0


def test_with_acceleration_and_traction_limits_and_lexicographic_stages() -> None:
    res = run("mpc", "position", POSITION_ONLY, 1.0, priority_mode="lexicographic",
              a_max=40.0, traction=True, decoupled=True)
    assert np.max(np.abs(res.e_phi)) < 1e-9
    assert within_bound(res)
    steps = np.abs(np.diff(np.vstack([np.zeros(3), res.qdot_cmd]), axis=0))
    assert steps.max() <= 40.0 * 0.01 * (1 + 1e-12)


@pytest.mark.parametrize("priority", ["position", "heading"])
def test_every_stage_of_the_plan_is_confined(priority: str) -> None:
    """Each stage's confined parts are ``[0, 1]`` times the task's ask along the nominal."""
    robot = volksbot()
    c = make_controller("mpc", robot, priority=priority, decoupled=True, period=0.01)
    assert isinstance(c, MPCGuidance)
    ref = paper_reference()
    c.command(0.0, PAPER_POSE0, ref)
    pb, plan = c.problem, c.last_plan
    assert pb is not None and plan is not None
    preview = pb.preview(0.0, PAPER_POSE0, ref)
    # The first solve linearises about the reference's feed-forward plan.
    poses = rollout(PAPER_POSE0, preview.twist, pb.intervals)
    starts = np.vstack([np.asarray(PAPER_POSE0)[None, :], poses[:-1]])
    rows = pb.decoupled_rows(starts, preview)
    m = pb.decoupled_rows_per_stage
    assert m == (1 if priority == "position" else 3)
    values = np.einsum("ij,ij->i", rows.coefficients, np.repeat(plan.twists, m, axis=0))
    assert np.all(values >= rows.lo - 1e-9) and np.all(values <= rows.hi + 1e-9)
    assert rows.own[0, 2] < 0  # the heading task asks to turn back towards 0
    assert rows.own[0, 2] - 1e-12 <= plan.twists[0, 2] <= 1e-12
    if priority == "heading":  # the command's velocity is a scaled eq. (23)
        v, own = plan.twists[0, :2], rows.own[0, :2]
        assert abs(v[0] * own[1] - v[1] * own[0]) < 1e-9 * (1 + float(np.hypot(*own)))


def test_option_is_described_and_refused_by_the_nonlinear_variant() -> None:
    robot = volksbot()
    law = make_controller("mpc", robot, decoupled=True, priority="heading", horizon=5)
    d = law.describe()
    assert d["decoupled"] is True and json.loads(json.dumps(d)) == d
    args = dict(d)
    assert make_controller(args.pop("name"), robot, **args).describe() == d
    with pytest.raises(OptionError, match="decoupled.*variant='ltv'"):
        make_controller("mpc", robot, variant="nonlinear", decoupled=True)
    with pytest.raises(OptionError, match="decoupled"):
        make_controller("mpc", robot, decoupled="yes")
