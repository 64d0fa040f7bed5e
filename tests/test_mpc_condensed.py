"""``solver="daqp"``: the LTV MPC's QP condensed onto the twists and solved by DAQP.

Held to the sparse QP's exact optimum from the active-set solver on the
very same data (random robots, poses, references, horizons, priorities,
decoupled rows, traction): feasible to DAQP's primal tolerance (``1e-6``), the
same cost to ``1e-7`` relative but for what those violations buy at the
multipliers' price, and its multipliers satisfy the sparse QP's stationarity.
Plus the properties of the closed loop (every wheel within its limit over the
whole plan) and the refusals.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from qpguide.errors import OptionError, SolverFallbackWarning
from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.ltv.condensed import condensed_qp, condensed_solve
from qpguide.guidance.mpc.ltv.solver import LTVSolver
from qpguide.references import Reference, circle
from qpguide.robot.kinematics import integrate_pose
from qpguide.robot.loader import load_robot
from tests.factories import MODELS, poses, references, volksbot

ROBOTS = ["volksbot", "omni4", "omni6", "robotino", "youbot", "volksbot_offset"]


def law(robot_name: str, H: int, priority: str, decoupled: bool, traction: bool,
        solver: str = "osqp") -> MPCGuidance:
    robot = load_robot(MODELS / f"{robot_name}.toml")
    extra = {"traction": True, "a_max": "traction"} if traction else {}
    return MPCGuidance(robot, priority=priority, horizon=H, period=0.01, decoupled=decoupled,
                       solver=solver, **extra)  # type: ignore[arg-type]


def cost(P: np.ndarray, q: np.ndarray, z: np.ndarray) -> float:
    return float(0.5 * z @ P @ z + q @ z)


@settings(max_examples=40, deadline=None)
@given(robot_name=st.sampled_from(ROBOTS), H=st.integers(1, 12),
       priority=st.sampled_from(["position", "heading"]), decoupled=st.booleans(),
       traction=st.booleans(), pose=poses(), reference=references(),
       steps=st.integers(1, 4))
def test_condensed_optimum_is_the_sparse_optimum(robot_name: str, H: int, priority: str,
                                                 decoupled: bool, traction: bool,
                                                 pose: tuple[float, float, float],
                                                 reference: Reference, steps: int) -> None:
    """The QP of a step (after ``steps - 1`` closed-loop steps: the curvature term in ``P``),
    solved condensed by DAQP and sparse by the active-set solver: one optimum (to DAQP's
    tolerance on the limits)."""
    c = law(robot_name, H, priority, decoupled, traction)
    be = c.backend
    assert isinstance(be, LTVSolver)
    x = pose
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverFallbackWarning)
        for k in range(steps):
            exact_before = be.shortcuts + be.refined
            q = c.command(0.01 * k, x, reference)
            if k < steps - 1:
                v = c.robot.J_pinv @ q
                x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]),
                                   0.01)
    # Only an exact sparse optimum (the shortcut's, or OSQP's refined) to compare with, not
    # OSQP's own eps 1e-6 answer where its active set had no exact solution.
    assume(not c.fallbacks and not be.dense_solves and be.shortcuts + be.refined > exact_before)
    qp = be.last_qp()
    assert c.last_plan is not None
    lin = be._linearisation()
    z_exact = be.problem.join(c.last_plan.poses, c.last_plan.twists)
    out = condensed_solve(be.patterns, qp.P.data, qp.q, qp.A.data, qp.l, qp.u, be._equality,
                          lin.A, lin.B)
    assert out is not None
    z, y = out
    P = (qp.P + qp.P.T).toarray()
    P[np.diag_indices_from(P)] /= 2.0
    A = qp.A.toarray()
    Az = A @ z
    scale = 1.0 + np.abs(qp.u)
    eq = be._equality
    assert np.all(np.abs(Az - qp.u)[eq] <= 1e-8 * scale[eq])  # the dynamics, exactly
    assert np.all(Az <= qp.u + 1e-6 * scale) and np.all(Az >= qp.l - 1e-6 * scale)
    j, j_exact = cost(P, qp.q, z), cost(P, qp.q, z_exact)
    # No better than the optimum but by what DAQP's violations of the limits buy at their
    # multipliers' price (weak duality of the perturbed QP), no worse than rounding.
    violation = np.maximum(np.maximum(Az - qp.u, qp.l - Az), 0.0)
    violation[eq] = 0.0
    slack = float(np.abs(y) @ violation)
    assert j_exact - j <= slack + 1e-9 * (1.0 + abs(j_exact))
    assert j - j_exact <= 1e-7 * (1.0 + abs(j_exact))
    # Stationarity of the sparse QP with the recovered multipliers.
    grad = P @ z + qp.q
    assert np.max(np.abs(grad + A.T @ y)) <= 1e-6 * (1.0 + np.max(np.abs(grad)))


@settings(max_examples=30, deadline=None)
@given(H=st.integers(1, 8), seed=st.integers(0, 2**31 - 1))
def test_condensed_data_is_the_substituted_qp(H: int, seed: int) -> None:
    """``T' P T`` and ``T' (P t + q)`` against the dense products, and ``x = Gamma u + chi``
    against the dynamics rolled forward stage by stage."""
    rng = np.random.default_rng(seed)
    be = MPCGuidance(volksbot(), horizon=H, period=0.01).backend
    assert isinstance(be, LTVSolver)
    pat = be.patterns
    A = rng.normal(size=(H, 3, 3))
    B = rng.normal(size=(H, 3, 3))
    d = rng.normal(size=3 * H)
    Pv = rng.normal(size=pat.P_rows.size)
    q = rng.normal(size=6 * H)
    Hc, f, G, chi = condensed_qp(A, B, d, Pv, pat.P_rows, pat.P_cols, q)
    u = rng.normal(size=3 * H)
    x = np.empty(3 * H)
    prev = np.zeros(3)
    for k in range(H):
        prev = (A[k] @ prev if k else 0.0) + B[k] @ u[3 * k:3 * k + 3] + d[3 * k:3 * k + 3]
        x[3 * k:3 * k + 3] = prev
    assert np.allclose(G @ u + chi, x, rtol=1e-12, atol=1e-12 * np.abs(x).max())
    P = np.zeros((6 * H, 6 * H))
    P[pat.P_rows, pat.P_cols] = Pv
    P[pat.P_cols, pat.P_rows] = Pv
    T = np.vstack([G, np.eye(3 * H)])
    t = np.concatenate([chi, np.zeros(3 * H)])
    tol = 1e-11 * (1.0 + np.abs(T.T @ np.abs(P) @ np.abs(T)).max())
    assert np.max(np.abs(Hc - T.T @ P @ T)) <= tol
    assert np.max(np.abs(f - T.T @ (P @ t + q))) <= tol * (1.0 + np.abs(t).max())


@settings(max_examples=25, deadline=None)
@given(robot_name=st.sampled_from(ROBOTS), H=st.integers(1, 10),
       priority=st.sampled_from(["position", "heading"]), decoupled=st.booleans(),
       traction=st.booleans(), pose=poses(), reference=references())
def test_every_wheel_within_its_limit_over_the_plan(robot_name: str, H: int, priority: str,
                                                    decoupled: bool, traction: bool,
                                                    pose: tuple[float, float, float],
                                                    reference: Reference) -> None:
    """The condensed plan's every stage, not only the command, keeps every wheel within its
    limit (to DAQP's primal tolerance)."""
    c = law(robot_name, H, priority, decoupled, traction, solver="daqp")
    x = pose
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverFallbackWarning)
        for k in range(3):
            qdot = c.command(0.01 * k, x, reference)
            assert np.all(np.abs(qdot) <= c.robot.qdot_max * (1 + 1e-12))
            if c.last_plan is not None and c.fallbacks == 0:
                wheels = c.last_plan.twists @ c.robot.J.T
                assert np.all(np.abs(wheels) <= c.robot.qdot_max * (1 + 1e-6) + 1e-6)
            v = c.robot.J_pinv @ qdot
            x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]), 0.01)


def test_closed_loop_follows_the_exact_mpc() -> None:
    """Paper start, saturated: the condensed loop's commands stay those of the exact MPC."""
    a, b = (law("volksbot", 10, "position", False, False, solver=s) for s in ("osqp", "daqp"))
    r = circle(radius=1.0, speed=0.2)
    x = (-1.0, -1.0, math.pi / 2)
    worst = 0.0
    saturated = 0
    for k in range(100):
        qa, qb = a.command(0.01 * k, x, r), b.command(0.01 * k, x, r)
        worst = max(worst, float(np.max(np.abs(qa - qb))))
        saturated += a.saturated
        v = a.robot.J_pinv @ qa
        x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]), 0.01)
    assert saturated > 0
    assert worst <= 1e-6 * float(a.robot.qdot_max.max())
    assert b.fallbacks == 0 and isinstance(b.backend, LTVSolver) and b.backend.condensed


def test_refused_where_it_does_not_apply() -> None:
    with pytest.raises(OptionError, match="'daqp'.*weighted mode only"):
        MPCGuidance(volksbot(), period=0.01, solver="daqp", priority_mode="lexicographic")
    with pytest.raises(OptionError, match="not a solver of variant 'nonlinear'"):
        MPCGuidance(volksbot(), period=0.01, solver="daqp", variant="nonlinear")
    with pytest.raises(OptionError, match="'bogus' is not a DAQP setting.*primal_tol"):
        MPCGuidance(volksbot(), period=0.01, solver="daqp", solver_options={"bogus": 1})
    c = MPCGuidance(volksbot(), period=0.01, solver="daqp", solver_options={"primal_tol": 1e-9})
    assert c.describe()["solver"] == "daqp"
    assert isinstance(c.backend, LTVSolver) and c.backend.daqp_settings == {"primal_tol": 1e-9}
    with pytest.raises(OptionError, match="qp: unknown value 'DAQP'; use one of osqp, daqp"):
        LTVSolver(c.backend.problem, qp="DAQP")
