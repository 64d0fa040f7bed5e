"""``"lexqp"``: level-1 optimality against independent solutions, priorities, limits, fallback."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear
from scipy.spatial import ConvexHull

import qpguide
from qpguide import RefSample, compute_metrics, make_controller, simulate
from qpguide.errors import SolverFallbackWarning
from qpguide.guidance.lexqp import backend_names
from qpguide.guidance.lexqp.geometry import clamp_to_interval, project_onto_polygon, pull_factor
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.tasks import task_terms
from tests.factories import (
    PAPER_POSE0,
    paper_reference,
    poses,
    references,
    robots,
    volksbot,
    youbot,
)

PRIORITIES = ["position", "heading"]
SOLVERS = ["osqp", "daqp-hierarchical", "qpsolvers:osqp", "qpsolvers:proxqp",
           "qpsolvers:clarabel", "qpsolvers:daqp"]
gains = st.floats(0.2, 5.0)

LEVEL1_TOL = 2e-6
"""Level-1 error agreement [m/s or rad/s] on well-conditioned robots (the models)."""


def level1_tol(robot: Robot) -> float:
    """:data:`LEVEL1_TOL` scaled by ``||J_n^+||``: solver tolerances (1e-7) are in units of
    the wheel limits and reach the twist through the pseudo-inverse."""
    smin = float(np.linalg.svd(robot.J / robot.qdot_max[:, None], compute_uv=False)[-1])
    return LEVEL1_TOL * max(1.0, 1.0 / smin)


def desired_twist(pose: tuple[float, float, float], s: RefSample, kr: float,
                  kphi: float) -> np.ndarray:
    """Body-frame ``[R' (rdot_d + Kr e_r), phidot_d + Kphi e_phi]`` from :mod:`qpguide.tasks`."""
    terms = task_terms(*pose, *s.r, *s.rdot, s.phi, s.phidot, kr, 0.0, kr, kphi)
    return np.array([terms[5] + terms[7], terms[6] + terms[8], terms[9] + terms[10]])


def level_errors(robot: Robot, qdot: np.ndarray, d: np.ndarray, priority: str
                 ) -> tuple[float, float]:
    """(level-1, level-2) task errors of a command in ``range(J)``."""
    xi = robot.J_pinv @ qdot
    ev = float(np.hypot(*(xi[:2] - d[:2])))
    ew = abs(float(xi[2] - d[2]))
    return (ev, ew) if priority == "position" else (ew, ev)


def twist_polytope_vertices(robot: Robot) -> np.ndarray:
    """Vertices of ``{xi : |J xi|_j <= qdot_max_j}``, by enumerating triples of facets."""
    Jn = robot.J / robot.qdot_max[:, None]
    planes = [(Jn[j], s) for j in range(robot.n_wheels) for s in (-1.0, 1.0)]
    out = []
    for (a1, b1), (a2, b2), (a3, b3) in itertools.combinations(planes, 3):
        A = np.array([a1, a2, a3])
        if abs(np.linalg.det(A)) < 1e-12:
            continue
        x = np.linalg.solve(A, [b1, b2, b3])
        if np.all(np.abs(Jn @ x) <= 1.0 + 1e-9):
            out.append(x)
    return np.array(out)


def brute_force_level1(vertices: np.ndarray, d: np.ndarray, priority: str) -> float:
    """Smallest level-1 error over the twist polytope, from its vertices.

    Heading priority: the admissible yaw rates form the interval spanned by the
    vertices. Position priority: the admissible body velocities form the convex
    hull of the projected vertices; the distance of ``v_d`` to it is 0 inside,
    else the distance to the nearest hull edge.
    """
    if priority == "heading":
        lo, hi = vertices[:, 2].min(), vertices[:, 2].max()
        return float(max(lo - d[2], d[2] - hi, 0.0))
    pts = vertices[:, :2]
    hull = ConvexHull(pts)
    p = d[:2]
    if np.all(hull.equations[:, :2] @ p + hull.equations[:, 2] <= 0.0):
        return 0.0
    best = math.inf
    for i, j in hull.simplices:
        a, b = pts[i], pts[j]
        s = float(np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + s * (b - a)))))
    return best


# --- level-1 optimality -------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["volksbot", "youbot"]), poses(), references(), st.floats(0, 20), gains,
       gains, st.sampled_from(PRIORITIES))
def test_level1_error_matches_a_brute_force_solution(
        model: str, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    robot = volksbot() if model == "volksbot" else youbot()
    d = desired_twist(pose, ref(t), kr, kphi)
    best = brute_force_level1(twist_polytope_vertices(robot), d, priority)
    for solver in ("osqp", "daqp-hierarchical"):
        c = make_controller("lexqp", robot, priority=priority, kr=kr, kphi=kphi, solver=solver)
        e1, _ = level_errors(robot, c.command(t, pose, ref), d, priority)
        assert c.fallbacks == 0
        assert e1 == pytest.approx(best, abs=LEVEL1_TOL), solver


@settings(max_examples=60, deadline=None)
@given(poses(), references(), st.floats(0, 20), gains, gains)
def test_position_level1_matches_scipy_bounded_least_squares_for_n3(
        pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float) -> None:
    """For N = 3, ``y = J_n xi`` is a change of variables: level 1 is a box-constrained LSQ."""
    robot = volksbot()
    d = desired_twist(pose, ref(t), kr, kphi)
    Jn_inv = np.linalg.inv(robot.J / robot.qdot_max[:, None])
    sol = lsq_linear(Jn_inv[:2], d[:2], bounds=(-1.0, 1.0), method="bvls", tol=1e-14)
    best = float(np.linalg.norm(Jn_inv[:2] @ sol.x - d[:2]))
    c = make_controller("lexqp", robot, priority="position", kr=kr, kphi=kphi)
    e1, _ = level_errors(robot, c.command(t, pose, ref), d, "position")
    assert e1 == pytest.approx(best, abs=LEVEL1_TOL)


@settings(max_examples=80, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(PRIORITIES))
def test_level1_error_is_never_worse_than_exact_or_sigma(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    d = desired_twist(pose, ref(t), kr, kphi)
    kw = {"priority": priority, "kr": kr, "kphi": kphi}
    lex = make_controller("lexqp", robot, **kw)
    e_lex, _ = level_errors(robot, lex.command(t, pose, ref), d, priority)
    for name in ("exact", "sigma"):
        e, _ = level_errors(robot, make_controller(name, robot, **kw).command(t, pose, ref), d,
                            priority)
        assert e_lex <= e + level1_tol(robot), name
    # On badly conditioned random robots OSQP may hit its iteration limit; the step then
    # is exact's (counted), and the inequality still holds.


@pytest.mark.filterwarnings("ignore::qpguide.SolverFallbackWarning")  # counted, skipped below
@settings(max_examples=40, deadline=None)
@given(robots(3, 6), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES))
def test_every_backend_finds_the_same_optimum(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str) -> None:
    d = desired_twist(pose, ref(t), 2.0, 2.0)
    errors = {}
    for solver in SOLVERS:
        c = make_controller("lexqp", robot, priority=priority, solver=solver)
        q = c.command(t, pose, ref)
        if c.fallbacks:  # ADMM may stall on a badly conditioned robot; tested below
            continue
        errors[solver] = level_errors(robot, q, d, priority)
    # DAQP is an active-set method: exact to rounding on these small problems, the reference.
    e1 = errors["daqp-hierarchical"][0]
    for solver, (a, _) in errors.items():
        assert a == pytest.approx(e1, abs=level1_tol(robot)), solver


def distance_to_polygon(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, p: np.ndarray) -> float:
    """Distance from ``p`` to ``{v : lo <= A v <= hi}`` (2-D), by enumerating its vertices."""
    lines = [(A[j], b) for j in range(A.shape[0]) for b in (lo[j], hi[j])]
    verts = []
    for (a1, b1), (a2, b2) in itertools.combinations(lines, 2):
        M = np.array([a1, a2])
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        v = np.linalg.solve(M, [b1, b2])
        if np.all(A @ v >= lo - 1e-9) and np.all(A @ v <= hi + 1e-9):
            verts.append(v)
    return brute_force_level1(np.column_stack([np.array(verts), np.zeros(len(verts))]),
                              np.array([p[0], p[1], 0.0]), "position")


def test_level2_keeps_level1_and_uses_the_remaining_freedom() -> None:
    """Heading priority on the Volksbot with a large position error: the yaw rate is met
    exactly and the translation is the closest point of the slice it leaves."""
    robot = volksbot()
    ref = qpguide.references.constant_pose((3.0, 1.0), 0.0)
    pose = (0.0, 0.0, 0.5)
    d = desired_twist(pose, ref(0.0), 2.0, 2.0)
    c = make_controller("lexqp", robot, priority="heading")
    q = c.command(0.0, pose, ref)
    xi = robot.J_pinv @ q
    assert c.saturated
    assert xi[2] == pytest.approx(d[2], abs=LEVEL1_TOL)  # |w_d| = 1 rad/s is admissible
    Jn = robot.J / robot.qdot_max[:, None]
    best = distance_to_polygon(Jn[:, :2], -1.0 - Jn[:, 2] * xi[2], 1.0 - Jn[:, 2] * xi[2], d[:2])
    assert best > 1.0  # the translation saturates
    assert float(np.linalg.norm(xi[:2] - d[:2])) == pytest.approx(best, abs=LEVEL1_TOL)


def test_position_priority_may_spin_to_translate_faster() -> None:
    """The difference to ``exact``: on the Volksbot a yaw rate frees headroom for translation,
    so lexqp reaches a speed ``exact`` cannot (which never rotates for the position task)."""
    robot = volksbot()
    ref = qpguide.references.constant_pose((10.0, 0.0), 0.0)
    pose = (0.0, 0.0, 0.0)
    kw = {"priority": "position"}
    lex = make_controller("lexqp", robot, **kw)
    ex = make_controller("exact", robot, **kw)
    v_lex = robot.J_pinv @ lex.command(0.0, pose, ref)
    v_ex = robot.J_pinv @ ex.command(0.0, pose, ref)
    assert np.hypot(*v_lex[:2]) > np.hypot(*v_ex[:2]) + 0.05
    assert abs(v_lex[2]) > 0.1  # it rotates although the heading error is zero
    assert lex.weights[0] > ex.weights[1]


# --- agreement where nothing saturates, and the bound --------------------------------------


@st.composite
def calm_states(draw: st.DrawFn) -> tuple[Reference, tuple[float, float, float], float]:
    """Slow references and a pose close to them: the paper's law does not saturate."""
    ref = qpguide.references.circle(draw(st.floats(0.3, 2.0)), draw(st.floats(-0.05, 0.05)),
                                    heading=draw(st.floats(-3, 3)),
                                    heading_rate=draw(st.floats(-0.1, 0.1)))
    t = draw(st.floats(0, 20))
    s = ref(t)
    off = st.floats(-0.01, 0.01)
    return ref, (s.r[0] + draw(off), s.r[1] + draw(off), s.phi + draw(off)), t


@settings(max_examples=100, deadline=None)
@given(robots(), calm_states(), st.sampled_from(PRIORITIES))
def test_without_saturation_all_laws_give_the_same_command(
        robot: Robot, state: tuple[Reference, tuple[float, float, float], float],
        priority: str) -> None:
    ref, pose, t = state
    kw = {"priority": priority}
    sig = make_controller("sigma", robot, **kw)
    q_sig = sig.command(t, pose, ref)
    if sig.saturated:  # slow robots: nothing to compare
        return
    q_unsat = make_controller("unsaturated", robot, **kw).command(t, pose, ref)
    for name in ("exact", "lexqp"):
        c = make_controller(name, robot, **kw)
        np.testing.assert_allclose(c.command(t, pose, ref), q_unsat, rtol=1e-12, atol=1e-12)
        assert not c.saturated, name
    np.testing.assert_allclose(q_sig, q_unsat, rtol=1e-12, atol=1e-12)


def test_calm_states_mostly_leave_the_volksbot_unsaturated() -> None:
    """Guards the previous test against vacuity."""
    robot = volksbot()
    ref = qpguide.references.circle(1.0, 0.05, heading_rate=0.05)
    sig = make_controller("sigma", robot)
    sig.command(1.0, (*ref(1.0).r, 0.05 + 0.003), ref)
    assert not sig.saturated


@settings(max_examples=80, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES),
       st.sampled_from(["osqp", "daqp-hierarchical", "qpsolvers:clarabel"]))
def test_the_wheel_bound_holds_exactly(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str, solver: str) -> None:
    c = make_controller("lexqp", robot, priority=priority, solver=solver)
    q = c.command(t, pose, ref)
    assert np.all(np.abs(q) <= robot.qdot_max)
    # The command is a rigid-body twist: it lies in range(J).
    np.testing.assert_allclose(robot.J @ (robot.J_pinv @ q), q, atol=1e-9 * robot.qdot_max.max())


def test_paper_experiment_high_priority_first_and_bound_used() -> None:
    robot = volksbot()
    for priority in PRIORITIES:
        c = make_controller("lexqp", robot, priority=priority)
        m = compute_metrics(simulate(robot, c, paper_reference(), PAPER_POSE0, 30.0, 0.01))
        assert m.first == priority
        assert m.max_bound_ratio <= 1.0
        assert m.bound_use_saturated == pytest.approx(1.0, abs=1e-6)
        assert m.fallbacks == 0


def test_rerun_after_reset_is_identical() -> None:
    robot = youbot()
    c = make_controller("lexqp", robot, priority="heading")
    a = simulate(robot, c, paper_reference(), PAPER_POSE0, 3.0, 0.01)
    b = simulate(robot, c, paper_reference(), PAPER_POSE0, 3.0, 0.01)
    np.testing.assert_array_equal(a.qdot_cmd, b.qdot_cmd)


def test_weights_are_achieved_fractions() -> None:
    robot = volksbot()
    c = make_controller("lexqp", robot, priority="position")
    assert c.task_names == ("rdot_d + Kr e_r", "phidot_d + Kphi e_phi")
    ref = paper_reference()
    c.command(0.0, PAPER_POSE0, ref)
    assert c.saturated and 0.0 < c.weights[0] < 0.2
    assert all(math.isnan(x) for x in c.capacities)
    s = ref(0.0)
    c.command(0.0, (s.r[0], s.r[1], s.phi), ref)
    assert not c.saturated
    assert c.weights[0] == 1.0 and math.isnan(c.weights[1])  # nothing to do for the heading


# --- acceleration limit ---------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["osqp", "daqp-hierarchical"])
@pytest.mark.parametrize("priority", PRIORITIES)
def test_acceleration_limit_is_respected(solver: str, priority: str) -> None:
    robot = volksbot()
    a_max, dt = 40.0, 0.01
    c = make_controller("lexqp", robot, priority=priority, solver=solver, a_max=a_max)
    res = simulate(robot, c, paper_reference(), PAPER_POSE0, 10.0, dt)
    steps = np.diff(np.vstack([np.zeros(robot.n_wheels), res.qdot_cmd]), axis=0)
    assert np.max(np.abs(steps)) <= a_max * dt * (1 + 1e-12)
    assert np.max(np.abs(steps)) >= a_max * dt * (1 - 1e-6)  # the limit is active
    assert np.all(np.abs(res.qdot_cmd) <= robot.qdot_max)
    assert res.fallbacks == 0
    free = compute_metrics(simulate(robot, make_controller("lexqp", robot, priority=priority),
                                    paper_reference(), PAPER_POSE0, 10.0, dt))
    assert compute_metrics(res).iae_position > free.iae_position  # it costs tracking


def test_acceleration_limit_per_wheel_and_during_fallback() -> None:
    robot = youbot()
    a = np.array([30.0, 60.0, 30.0, 60.0])
    c = make_controller("lexqp", robot, a_max=a, max_iter=1)
    with pytest.warns(SolverFallbackWarning):
        res = simulate(robot, c, paper_reference(), PAPER_POSE0, 2.0, 0.01)
    assert res.fallbacks > 0
    steps = np.diff(np.vstack([np.zeros(4), res.qdot_cmd]), axis=0)
    assert np.all(np.abs(steps) <= a * 0.01 * (1 + 1e-12))


# --- solver failure -------------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["osqp", "daqp-hierarchical", "qpsolvers:osqp"])
def test_solver_failure_falls_back_to_exact_and_is_counted(solver: str) -> None:
    robot = volksbot()
    ref = paper_reference()
    c = make_controller("lexqp", robot, solver=solver, max_iter=1)
    ex = make_controller("exact", robot)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(robot, c, ref, PAPER_POSE0, 1.0, 0.01)
    fallback_warnings = [w for w in caught if issubclass(w.category, SolverFallbackWarning)]
    assert len(fallback_warnings) == 1  # once per run, never silent
    assert solver in str(fallback_warnings[0].message)
    # Every step of the first second saturates; every solve hits the iteration limit.
    assert res.saturated.all()
    assert res.fallbacks == c.fallbacks == res.qdot_cmd.shape[0]
    assert compute_metrics(res).fallbacks == res.fallbacks
    for k in (0, 37, 99):
        pose = tuple(res.pose[k])
        np.testing.assert_array_equal(res.qdot_cmd[k], ex.command(res.t[k], pose, ref))
    # reset() (done by simulate) re-arms the warning and clears the count.
    with pytest.warns(SolverFallbackWarning):
        res2 = simulate(robot, c, ref, PAPER_POSE0, 0.5, 0.01)
    assert res2.fallbacks == 50


@settings(max_examples=200, deadline=None)
@given(st.integers(3, 8).flatmap(lambda n: st.tuples(
    st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=n, max_size=n),
    st.lists(st.floats(0.05, 2.0), min_size=n, max_size=n),
    st.lists(st.floats(0.05, 2.0), min_size=n, max_size=n))),
    st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)),
    st.tuples(st.floats(-20, 20), st.floats(-20, 20)))
def test_polygon_projection_matches_vertex_enumeration(
        data: tuple[list[tuple[float, float]], list[float], list[float]],
        centre: tuple[float, float], p: tuple[float, float]) -> None:
    rows, below, above = data
    A = np.array(rows)
    if np.linalg.matrix_rank(A, tol=1e-6) < 2:
        return  # an unbounded strip: not a level-2 set (rank J = 3)
    c = A @ np.array(centre)  # the polygon contains `centre`: lo < A c < hi
    lo, hi = c - np.array(below), c + np.array(above)
    v = np.array(project_onto_polygon(A.tolist(), lo.tolist(), hi.tolist(), p, centre))
    assert np.all(A @ v >= lo - 1e-9) and np.all(A @ v <= hi + 1e-9)
    assert float(np.linalg.norm(v - p)) == pytest.approx(
        distance_to_polygon(A, lo, hi, np.array(p)), abs=1e-9)


@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(0.01, 2), st.floats(0.01, 2)),
                min_size=1, max_size=8), st.floats(-0.1, 0.1), st.floats(-50, 50))
def test_interval_clamp_is_the_one_dimensional_qp(
        rows: list[tuple[float, float, float]], centre: float, target: float) -> None:
    a = np.array([r[0] for r in rows])
    lo = a * centre - np.array([r[1] for r in rows])
    hi = a * centre + np.array([r[2] for r in rows])
    z = clamp_to_interval(a.tolist(), lo.tolist(), hi.tolist(), target, centre)
    assert np.all(a * z >= lo - 1e-12) and np.all(a * z <= hi + 1e-12)
    grid = np.linspace(z - 1.0, z + 1.0, 2001)
    ok = np.all((np.outer(grid, a) >= lo - 1e-12) & (np.outer(grid, a) <= hi + 1e-12), axis=1)
    assert abs(z - target) <= float(np.min(np.abs(grid[ok] - target))) + 1e-12


def pull_into_box(x: np.ndarray, anchor: np.ndarray, Jn: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray) -> np.ndarray:
    """``anchor + s (x - anchor)`` with the largest ``s`` in ``[0, 1]`` that keeps
    ``lo <= Jn x <= hi`` (a ratio test per wheel; ``anchor`` must be in the box);
    ``x`` itself if it is in the box."""
    s = pull_factor(Jn.tolist(), x.tolist(), anchor.tolist(), lo.tolist(), hi.tolist())
    if s >= 1.0:
        return x
    return anchor + s * (x - anchor)


def test_pull_into_box_is_a_ratio_test() -> None:
    Jn = np.eye(3)
    lo, hi = -np.ones(3), np.ones(3)
    x = np.array([2.0, 0.5, -4.0])
    out = pull_into_box(x, np.zeros(3), Jn, lo, hi)
    np.testing.assert_allclose(out, x / 4.0)
    inside = np.array([0.1, 0.2, 0.3])
    assert pull_into_box(inside, np.zeros(3), Jn, lo, hi) is inside


# --- options --------------------------------------------------------------------------------


def test_options_are_validated() -> None:
    robot = volksbot()
    with pytest.raises(TypeError, match="solvr"):
        make_controller("lexqp", robot, solvr="osqp")
    with pytest.raises(ValueError, match="solver"):
        make_controller("lexqp", robot, solver="gurobi-please")
    with pytest.raises(ValueError, match="solver: unknown value 'proxqp'.*'qpsolvers:proxqp'"):
        make_controller("lexqp", robot, solver="proxqp")  # one spelling per solver
    with pytest.raises(TypeError, match="unknown option.*dt"):
        make_controller("lexqp", robot, a_max=10.0, dt=0.01)  # the period is the loop's
    with pytest.raises(ValueError, match="a_max"):
        make_controller("lexqp", robot, a_max=-1.0)
    with pytest.raises(ValueError, match="a_max"):
        make_controller("lexqp", robot, a_max=[1.0, 2.0])
    with pytest.raises(ValueError, match="max_iter"):
        make_controller("lexqp", robot, max_iter=0)
    assert "qpsolvers:osqp" in backend_names() and "osqp" in backend_names()
    d = make_controller("lexqp", robot, solver="daqp-hierarchical", a_max=5.0).describe()
    assert d["solver"] == "daqp-hierarchical" and d["a_max"] == [5.0, 5.0, 5.0]
    # Without the loop's period the first command cannot be rate limited: a clear error.
    c = make_controller("lexqp", robot, a_max=5.0)
    with pytest.raises(qpguide.OptionError, match="start_run"):
        c.command(0.0, PAPER_POSE0, paper_reference())


@pytest.mark.parametrize("solver", ["osqp", "daqp-hierarchical", "qpsolvers:osqp"])
def test_max_iter_is_the_validated_int(solver: str) -> None:
    """``max_iter=4000.0`` (as a TOML or JSON file may give it) reaches the solver as ``4000``.

    Before, the float was validated and then passed on as it was: OSQP refused it at set-up
    ("incompatible function arguments", reported as bad solver_options), and through
    qpsolvers every saturated step fell back to ``exact``.
    """
    robot = volksbot()
    law = make_controller("lexqp", robot, solver=solver, max_iter=4000.0)
    assert law.max_iter == 4000 and type(law.max_iter) is int
    assert law.describe()["max_iter"] == 4000
    with warnings.catch_warnings():
        warnings.simplefilter("error", SolverFallbackWarning)
        res = simulate(robot, law, paper_reference(), PAPER_POSE0, 0.3)
    assert res.saturated.any() and res.fallbacks == 0


@pytest.mark.parametrize("bad", [50.5, 0, 0.0, -3, True, "50", math.inf, math.nan])
def test_max_iter_that_is_not_a_whole_number_is_refused(bad: object) -> None:
    with pytest.raises(qpguide.OptionError, match="max_iter: must be an integer >= 1"):
        make_controller("lexqp", volksbot(), max_iter=bad)  # type: ignore[arg-type]
