"""Degenerate vertices of the LTV MPC's QP: more wheel rows at their bounds than twist components.

Four omni wheels in an X (``models/omni4.toml``) driven flat out along a diagonal saturate
all four wheels at once: four active rows on the three components of each stage's twist, a
singular KKT system of the optimum's active set. The active-set solver leaves out the rows
that depend on the others (:func:`~qpguide.guidance.mpc.ltv.active_set.independent_rows`),
and its answers are still the exact optima, not OSQP's approximations.
"""

from __future__ import annotations

import math

import daqp
import numpy as np
import pytest

from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.ltv import active_set
from qpguide.guidance.mpc.ltv.solver import LTVSolver
from qpguide.limits import solver_bounds
from qpguide.references import circle
from qpguide.robot.kinematics import integrate_pose
from qpguide.robot.loader import load_robot
from tests.factories import MODELS

H = 10


def wheels_at_bound(be: LTVSolver, z: np.ndarray) -> np.ndarray:
    """Wheel rows at a bound per stage (H,) for the solution ``z`` of the last QP."""
    qp = be.last_qp()
    Az = qp.A @ z
    tol = 1e-9 * (1.0 + np.abs(qp.u))
    at = (np.abs(Az - qp.u) <= tol) | (np.abs(Az - qp.l) <= tol)
    n_eq, N = be.patterns.n_eq, be.problem.robot.n_wheels
    out: np.ndarray = at[n_eq:n_eq + N * H].reshape(H, N).sum(axis=1)
    return out


def dense_optimum(be: LTVSolver) -> np.ndarray:
    """The last QP solved densely by DAQP (an independent active-set method)."""
    qp = be.last_qp()
    P = (qp.P + qp.P.T).toarray()
    P[np.diag_indices_from(P)] /= 2.0
    eq = be._equality
    bl, bu = solver_bounds(qp.l, qp.u)
    x, _, flag, _ = daqp.solve(P, qp.q, qp.A.toarray(), bu, bl,
                               np.where(eq, 5, 0).astype(np.intc))
    assert flag in (1, 2)
    return np.asarray(x, dtype=float)


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("priority", ["position", "heading"])
def test_degenerate_vertices_are_solved_exactly(compiled: bool, priority: str) -> None:
    """Every step of the saturated start is answered exactly (by the active-set solve, from
    its own guess, OSQP's or DAQP's active set; none by OSQP alone), four wheels are at their
    bounds in some stage of the steps, and the answer is the QP's optimum as DAQP finds it."""
    robot = load_robot(MODELS / "omni4.toml")
    law = MPCGuidance(robot, priority=priority, horizon=H, period=0.01,
                      solver_options={"compiled": compiled})
    be = law.backend
    assert isinstance(be, LTVSolver)
    x = (-1.0, -1.0, math.pi / 2)
    ref = circle(radius=1.0, speed=0.2)
    steps = 30
    degenerate = 0
    for k in range(steps):
        exact_before = be.shortcuts + be.refined + be.dense_solves
        q = law.command(0.01 * k, x, ref)
        assert be.shortcuts + be.refined + be.dense_solves == exact_before + 1, k
        plan = law.last_plan
        assert plan is not None
        z = be.problem.join(plan.poses, plan.twists)
        degenerate += bool((wheels_at_bound(be, z) == robot.n_wheels).any())
        z_dense = dense_optimum(be)
        assert np.max(np.abs(robot.J @ (z[3 * H:3 * H + 3] - z_dense[3 * H:3 * H + 3]))) <= 1e-6
        v = robot.J_pinv @ q
        x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]), 0.01)
    assert law.fallbacks == 0 and be.shortcuts > steps // 2  # the fast path answers most
    assert degenerate > 0  # (all 30 steps under position priority, 17 under heading)


def test_independent_rows_leave_out_one_wheel_per_degenerate_stage() -> None:
    """At the optimum's full active set (four wheels per degenerate stage: singular), the
    reduction leaves out exactly one wheel row of each such stage, and the reduced set's KKT
    solution is the optimum with multipliers of the right signs."""
    robot = load_robot(MODELS / "omni4.toml")
    law = MPCGuidance(robot, horizon=H, period=0.01)
    be = law.backend
    assert isinstance(be, LTVSolver)
    law.command(0.0, (-1.0, -1.0, math.pi / 2), circle(radius=1.0, speed=0.2))
    plan = law.last_plan
    assert plan is not None
    z = be.problem.join(plan.poses, plan.twists)
    qp = be.last_qp()
    Az = qp.A @ z
    eq = be._equality
    tol = 1e-9 * (1.0 + np.abs(qp.u))
    upper = ~eq & (np.abs(Az - qp.u) <= tol)
    lower = ~eq & (np.abs(Az - qp.l) <= tol)
    n_eq, N = be.patterns.n_eq, robot.n_wheels
    per_stage = (upper | lower)[n_eq:n_eq + N * H].reshape(H, N).sum(axis=1)
    assert (per_stage == N).any()
    args = (be.patterns, qp.P.data, qp.q, qp.A.data, qp.l, qp.u)
    reduced = active_set.independent_rows(*args, eq, upper, lower)
    assert reduced is not None
    up, low = reduced
    kept = (up | low)[n_eq:n_eq + N * H].reshape(H, N).sum(axis=1)
    assert np.array_equal(kept, np.where(per_stage == N, N - 1, per_stage))
    sol = active_set.active_set_solution(*args, up, low, None, 0, equality=eq)
    assert sol is not None  # no correction needed: feasible, multipliers of the right signs
    assert np.max(np.abs(sol[0] - z)) <= 1e-9 * (1.0 + np.max(np.abs(z)))
