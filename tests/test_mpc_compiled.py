"""The LTV MPC's compiled step (:mod:`qpguide.guidance.mpc.ltv.compiled`) against its numpy form.

Each compiled function is held to the numpy code it replaces, on random
data, and the whole closed loop with ``compiled=True`` to the one with
``compiled=False`` (robots, priorities, decoupled, traction, horizons 1 to
80, saturated starts). The compiled functions do the numpy code's operations
in its order, with the same LAPACK routines, so on this machine they agree
to the bit; the tolerances (``1e-12`` relative) leave room for another
numpy whose ``einsum`` sums three or four products in another order.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qpguide.errors import SolverFallbackWarning
from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.discretisation import (
    JACOBIAN_SERIES_THRESHOLD,
    SERIES_THRESHOLD,
    linearise,
)
from qpguide.guidance.mpc.ltv import active_set, compiled
from qpguide.guidance.mpc.ltv.curvature import curvature_values
from qpguide.guidance.mpc.ltv.solver import LTVSolver
from qpguide.guidance.mpc.problem import GROUPS, MPCProblem
from qpguide.references import Reference, circle, lemniscate
from qpguide.robot.kinematics import integrate_pose
from qpguide.robot.loader import load_robot
from tests.factories import MODELS, volksbot

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

REL = 1e-12


def close(a: np.ndarray, b: np.ndarray, rel: float = REL) -> bool:
    scale = max(1.0, float(np.max(np.abs(a), initial=0.0)))
    return bool(np.max(np.abs(a - b), initial=0.0) <= rel * scale)


def backend(H: int, **kw: object) -> LTVSolver:
    c = MPCGuidance(volksbot(), horizon=H, period=0.01, **kw)  # type: ignore[arg-type]
    assert isinstance(c.backend, LTVSolver)
    return c.backend


twist_rows = st.tuples(st.floats(-2, 2), st.floats(-2, 2),
                       st.one_of(st.floats(-1e-5, 1e-5), st.floats(-12, 12)))


@settings(max_examples=60, deadline=None)
@given(H=st.integers(1, 30), data=st.data())
def test_step_qp_data_is_the_numpy_linearisation(H: int, data: st.DataObject) -> None:
    """Poses, Jacobians, curvature terms, ``d``, the bounds, ``zbar`` and ``A``'s values: those
    of the numpy code."""
    be = backend(H)
    pat = be.patterns
    u = np.array(data.draw(st.lists(twist_rows, min_size=H, max_size=H)), dtype=float)
    pose = np.array(data.draw(st.tuples(st.floats(-5, 5), st.floats(-5, 5),
                                        st.floats(-7, 7))), dtype=float)
    h = be.problem.intervals
    lo_limits, hi_limits = be.problem.bounds(np.zeros(3), 0.01)
    traj, A, B = np.empty((H + 1, 3)), np.zeros((H, 3, 3)), np.zeros((H, 3, 3))
    terms = np.empty((12, H))
    lo, hi, zbar, Ax = compiled.step_qp_data(pose, u, h, pat.A_perm, pat.constraint_values,
                                             SERIES_THRESHOLD, JACOBIAN_SERIES_THRESHOLD,
                                             lo_limits, hi_limits, traj, A, B, terms)
    lin = linearise(pose, u, h)
    d = lin.poses - np.einsum("kij,kj->ki", lin.B, u)
    d[1:] -= np.einsum("kij,kj->ki", lin.A[1:], lin.poses[:-1])
    assert np.array_equal(traj[1:], lin.poses) and np.array_equal(traj[:-1], lin.starts)
    assert np.array_equal(A, lin.A) and np.array_equal(B, lin.B)
    assert lin._terms is not None
    assert np.array_equal(terms, np.array(lin._terms))
    assert close(lo[:3 * H], d.ravel()) and np.array_equal(lo[:3 * H], hi[:3 * H])
    assert np.array_equal(lo[3 * H:], lo_limits) and np.array_equal(hi[3 * H:], hi_limits)
    assert np.array_equal(zbar, be.problem.join(lin.poses, u))
    assert np.array_equal(Ax, pat.A_values(lin.A, lin.B))


@settings(max_examples=60, deadline=None)
@given(H=st.integers(1, 30), seed=st.integers(0, 2**31 - 1),
       lam_scale=st.sampled_from([0.0, 1e-3, 1.0, 1e3]))
def test_curvature_step_is_the_numpy_curvature(H: int, seed: int, lam_scale: float) -> None:
    """The eigen-clipped curvature and ``C zbar``: those of :func:`curvature_values`."""
    rng = np.random.default_rng(seed)
    pat = backend(H).patterns
    u = rng.normal(size=(H, 3)) * [1.0, 1.0, 5.0]
    lin = linearise(rng.normal(size=3), u, pat.problem.intervals)
    lam = lam_scale * rng.normal(size=(H, 3))
    z = rng.normal(size=6 * H)
    values, c_zbar = curvature_values(pat, lin, lam, z)
    assert lin._terms is not None
    v2, c2, ok = compiled.curvature_step(np.array(lin._terms), lam, pat.curvature_slots,
                                         pat.curvature_take, pat.curvature_index,
                                         pat.P_rows.size, z)
    assert ok
    assert close(v2, values) and close(c2, c_zbar)
    # The clipped blocks are positive semi-definite: C is, on P's pattern.
    C = np.zeros((6 * H, 6 * H))
    C[pat.P_rows, pat.P_cols] = v2
    C[pat.P_cols, pat.P_rows] = v2
    assert np.linalg.eigvalsh(C).min() >= -1e-9 * max(1.0, np.abs(v2).max())


def test_active_set_passes_agree_on_closed_loop_qps() -> None:
    """Every QP of a saturated closed loop: the compiled passes give the numpy passes' answer
    (accepted or not, and the same optimum), from the unsaturated and from a wrong guess."""
    c = MPCGuidance(volksbot(), horizon=12, period=0.01, traction=True, a_max="traction")
    be = c.backend
    assert isinstance(be, LTVSolver)
    ref = circle(radius=1.0, speed=0.2)
    x = (-1.0, -1.0, math.pi / 2)
    rng = np.random.default_rng(3)
    seen = 0
    for k in range(60):
        q = c.command(0.01 * k, x, ref)
        qp = be.last_qp()
        m = qp.l.size
        eq = be._equality
        assert be._qp.active is not None
        up0, low0 = be._qp.active  # the optimum's active set
        flip = rng.random(m) < 0.05
        for upper, lower in ((up0, low0), (up0 ^ (flip & ~eq), low0),
                             (np.zeros(m, dtype=bool), np.zeros(m, dtype=bool))):
            args = (be.patterns, qp.P.data, qp.q, qp.A.data, qp.l, qp.u, upper, lower, None, 3)
            a = active_set.active_set_solution(*args, equality=eq, compiled=False)
            b = active_set.active_set_solution(*args, equality=eq, compiled=True)
            assert (a is None) == (b is None)
            if a is not None and b is not None:
                seen += 1
                assert close(a[0], b[0]) and close(a[1], b[1])
        v = volksbot().J_pinv @ q
        x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]), 0.01)
    assert seen >= 20  # both outcomes occur: accepted sets too (42 of the 180 here)


CASES = [
    ("volksbot", 1, "position", False, False, "weighted", "circle"),
    ("volksbot", 5, "heading", False, True, "weighted", "circle"),
    ("volksbot", 20, "position", True, False, "weighted", "lemniscate"),
    ("omni4", 40, "heading", True, False, "weighted", "circle"),
    ("omni6", 10, "position", True, True, "weighted", "circle"),
    ("robotino", 20, "heading", False, True, "weighted", "lemniscate"),
    ("youbot", 80, "position", False, False, "weighted", "circle"),
    ("volksbot", 20, "position", False, False, "lexicographic", "circle"),
    ("omni4", 10, "heading", True, False, "lexicographic", "lemniscate"),
]


@pytest.mark.parametrize("robot_name,H,priority,decoupled,traction,mode,ref_name", CASES)
def test_closed_loop_commands_equal_the_numpy_path(robot_name: str, H: int, priority: str,
                                                   decoupled: bool, traction: bool, mode: str,
                                                   ref_name: str) -> None:
    """Saturated closed loops: every command of the compiled path is the numpy path's."""
    robot = load_robot(MODELS / f"{robot_name}.toml")
    extra = {"traction": True, "a_max": "traction"} if traction else {}
    laws = [MPCGuidance(robot, priority=priority, horizon=H, period=0.01, decoupled=decoupled,
                        priority_mode=mode, solver_options={"compiled": flag},
                        **extra)  # type: ignore[arg-type]
            for flag in (False, True)]
    assert [law.backend.compiled for law in laws]  # type: ignore[union-attr] == [False, True]
    ref: Reference = (circle(radius=1.0, speed=0.2) if ref_name == "circle"
                      else lemniscate(size=1.0, frequency=0.3))
    x = (-1.0, -1.0, math.pi / 2)
    saturated = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", SolverFallbackWarning)
        for k in range(60):
            q0, q1 = (law.command(0.01 * k, x, ref) for law in laws)
            assert close(q1, q0), k
            saturated += laws[0].saturated
            v = robot.J_pinv @ q0
            x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]), 0.01)
    assert saturated > 0  # the limits took part


def problem_costs(problem: MPCProblem, z: np.ndarray, p: np.ndarray) -> dict[str, float]:
    """``J_g = |S_g z + U_g p|^2`` of every group."""
    out = {}
    for g in GROUPS:
        r = problem.S[g] @ z + problem.U[g] @ p
        out[g] = float(r @ r)
    return out


@pytest.mark.parametrize("flag", [False, True])
def test_plan_costs_are_the_problem_costs(flag: bool) -> None:
    """The costs a plan reports (computed when first read) are ``|S_g z + U_g p|^2`` of its
    solution, by :func:`problem_costs`, at every step of a saturated closed loop."""
    c = MPCGuidance(volksbot(), horizon=10, period=0.01, solver_options={"compiled": flag})
    be = c.backend
    assert isinstance(be, LTVSolver)
    ref = circle(radius=1.0, speed=0.2)
    x = (-1.0, -1.0, math.pi / 2)
    for k in range(20):
        q = c.command(0.01 * k, x, ref)
        plan = c.last_plan
        assert plan is not None
        z = be.problem.join(plan.poses, plan.twists)
        want = problem_costs(be.problem, z, be._p)
        assert set(plan.costs) == set(want) and len(plan.costs) == 3
        for g, v in want.items():
            assert abs(plan.costs[g] - v) <= 1e-12 * max(1.0, abs(v))
        v = volksbot().J_pinv @ q
        x = integrate_pose(x[0], x[1], x[2], float(v[0]), float(v[1]), float(v[2]), 0.01)
