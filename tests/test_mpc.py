"""``"mpc"``: LQR optimality, limits, zero error, variants agreeing, priorities, fallbacks."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpguide
from qpguide import check_feasibility, make_controller, simulate
from qpguide.errors import SolverFallbackWarning
from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.plan import Plan
from qpguide.guidance.mpc.problem import LEXICOGRAPHIC_ATOL
from qpguide.references import circle, constant_pose
from qpguide.robot.kinematics import rotation
from qpguide.robot.model import Robot
from tests.factories import (
    PAPER_POSE0,
    paper_reference,
    poses,
    references,
    robots,
    volksbot,
    youbot,
)

VARIANTS = [("ltv", "osqp"), ("nonlinear", "sqpmethod"), ("nonlinear", "ipopt")]
MODES = ["weighted", "lexicographic"]
PRIORITIES = ["position", "heading"]


def fast_robot(robot: Robot, qdot_max: float = 1e4) -> Robot:
    """The same geometry with wheel limits that never bind."""
    wheels = [dataclasses.replace(w, qdot_max=qdot_max) for w in robot.wheels]
    return Robot.from_wheels(robot.name + "-unlimited", wheels)


# ---------------------------------------------------------------- LQR special case
def finite_horizon_lqr(A: np.ndarray, Bs: list[np.ndarray], Qs: list[np.ndarray],
                       Rs: list[np.ndarray], Ns: list[np.ndarray], Qf: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Backward Riccati recursion of ``sum_k s'Qs + u'Ru + 2 s'N u + s_H' Qf s_H``.

    Returns ``P_0`` (value ``s_0' P_0 s_0``) and the first gain ``K_0`` (``u_0 = -K_0 s_0``).
    """
    P = Qf
    K = np.zeros((Bs[0].shape[1], A.shape[0]))
    for B, Q, R, N in zip(reversed(Bs), reversed(Qs), reversed(Rs), reversed(Ns), strict=True):
        G = R + B.T @ P @ B
        K = np.linalg.solve(G, B.T @ P @ A + N.T)
        P = Q + A.T @ P @ A - (A.T @ P @ B + N) @ K
        P = 0.5 * (P + P.T)
    return P, K


@pytest.mark.parametrize("priority", PRIORITIES)
@pytest.mark.parametrize(("horizon", "period"), [(1, 0.1), (6, 0.1), (15, 0.1), (12, 0.03)])
def test_unconstrained_cost_is_the_finite_horizon_lqr_value(priority: str, horizon: int,
                                                            period: float) -> None:
    """Fixed heading, unbounded wheels: the MPC is a finite-horizon LQR problem.

    Regulation to a constant pose linearised about the zero twist is exactly
    ``e_r+ = e_r - h R(phi_0) v``, ``e_phi+ = e_phi - h w`` (the position moves
    with the heading frozen at ``phi_0``). The LQR below is built from the
    cost's definition (eqs. (23)-(24) gains, input-rate term on the wheel
    speeds), independently of the MPC's residual matrices, with the previous
    twist as extra state for the rate term and time-varying steps.
    """
    robot = fast_robot(volksbot())
    Kr = np.array([[2.0, 0.5], [0.5, 1.0]])
    kphi, h, W, rho = 1.5, 0.1, 1000.0, 1e9
    c = MPCGuidance(robot, priority=priority, kr=Kr, kphi=kphi, horizon=horizon, step=h,
                    period=period, rate_weight=rho, priority_weight=W)
    ref = constant_pose((0.4, -0.3), 0.2)
    pose = (0.1, 0.05, 0.9)
    q = c.command(0.0, pose, ref)
    plan = c.last_plan
    assert plan is not None and plan.ok
    wp, wh = (W, 1.0) if priority == "position" else (1.0, W)
    mpc_value = wp * plan.costs["position"] + wh * plan.costs["heading"] + plan.costs["rate"]
    R0 = rotation(pose[2])
    D = robot.J / robot.qdot_max[:, None]
    DD = rho * D.T @ D
    A = np.zeros((6, 6))
    A[:3, :3] = np.eye(3)
    Bs, Qs, Rs, Ns = [], [], [], []
    for k in range(horizon):
        hk = period if k == 0 else h
        B = np.zeros((6, 3))
        B[:2, :2] = -hk * R0
        B[2, 2] = -hk
        B[3:, :] = np.eye(3)
        Q = np.zeros((6, 6))
        Q[:2, :2] = wp * hk * Kr @ Kr
        Q[2, 2] = wh * hk * kphi**2
        Q[3:, 3:] = DD
        R = np.diag([wp * hk, wp * hk, wh * hk]) + DD
        N = np.zeros((6, 3))
        N[3:, :] = -DD
        Bs.append(B)
        Qs.append(Q)
        Rs.append(R)
        Ns.append(N)
    Qf = np.zeros((6, 6))
    Qf[:2, :2] = wp * Kr
    Qf[2, 2] = wh * kphi
    P0, K0 = finite_horizon_lqr(A, Bs, Qs, Rs, Ns, Qf)
    s0 = np.array([0.4 - pose[0], -0.3 - pose[1], 0.2 - pose[2], 0.0, 0.0, 0.0])
    assert mpc_value == pytest.approx(float(s0 @ P0 @ s0), rel=1e-7)
    np.testing.assert_allclose(plan.twists[0], -K0 @ s0, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(q, robot.J @ (-K0 @ s0), rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------------------ limits
@pytest.mark.parametrize(("variant", "solver"), VARIANTS)
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("priority", PRIORITIES)
def test_every_command_respects_the_wheel_and_acceleration_bounds(variant: str, solver: str,
                                                                  mode: str,
                                                                  priority: str) -> None:
    robot = volksbot()
    dt, a_max = 0.01, 40.0
    duration = 2.0 if variant == "ltv" else 0.5
    c = make_controller("mpc", robot, priority=priority, variant=variant, solver=solver,
                        priority_mode=mode, a_max=a_max, horizon=10)
    res = simulate(robot, c, paper_reference(), PAPER_POSE0, duration, dt)
    qmax = robot.qdot_max
    assert np.all(np.abs(res.qdot_cmd) <= qmax)
    steps = np.diff(np.vstack([np.zeros(robot.n_wheels), res.qdot_cmd]), axis=0)
    assert np.max(np.abs(steps)) <= a_max * dt * (1.0 + 1e-12)
    # The bound is not simply never approached: the paper's start saturates.
    assert np.max(np.abs(res.qdot_cmd) / qmax) > 0.999
    assert res.fallbacks == 0


@settings(max_examples=25, deadline=None)
@given(robots(max_wheels=6), poses(), references(), st.sampled_from(MODES),
       st.sampled_from(PRIORITIES), st.floats(0.0, 20.0))
def test_wheel_bound_holds_for_any_robot_pose_and_reference(robot: Robot,
                                                            pose: tuple[float, float, float],
                                                            ref: object, mode: str,
                                                            priority: str, t: float) -> None:
    c = MPCGuidance(robot, priority=priority, priority_mode=mode, horizon=8, period=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverFallbackWarning)
        q = c.command(t, pose, ref)  # type: ignore[arg-type]
    assert np.all(np.abs(q) <= robot.qdot_max)
    # N > 3: the command stays in range(J) (no wheels fighting).
    np.testing.assert_allclose(robot.J @ (robot.J_pinv @ q), q, atol=1e-9 * robot.qdot_max.max())


# ------------------------------------------------------------------- zero error
@pytest.mark.parametrize(("variant", "solver"), VARIANTS)
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("step", [0.01, 0.1])
def test_zero_initial_error_stays_zero_on_a_feasible_reference(variant: str, solver: str,
                                                               mode: str, step: float) -> None:
    """Starting on a reference that meets eqs. (36)-(37), the error stays at solver precision.

    Holds with a prediction step ten times the guidance period too, because the
    first prediction interval is the guidance period. ``rate_weight = 0``: with
    the rate term the start from rest is (rightly) penalised.
    """
    robot = volksbot()
    ref = circle(1.0, 0.2, heading=0.3, heading_rate=0.4)
    assert check_feasibility(robot, ref, 3.0).feasible
    s = ref(0.0)
    c = make_controller("mpc", robot, variant=variant, solver=solver, priority_mode=mode,
                        step=step, horizon=10, rate_weight=0.0)
    res = simulate(robot, c, ref, (s.r[0], s.r[1], s.phi), 1.0 if variant == "ltv" else 0.3)
    # IPOPT stops at its own (interior-point) tolerance, the SQP at its QPs' (OSQP's relative
    # termination, 1e-6, leaves ~1e-5 in the low-priority directions); the LTV path solves its
    # KKT system exactly.
    tol = {"ipopt": 1e-4, "sqpmethod": 3e-5, "osqp": 1e-8}[solver]
    if mode == "lexicographic" and solver != "ipopt":
        # The stated tolerance: J_high <= (1 + tol) J_high* + 1e-9 with J_high* = 0.
        tol = 3e-4
    assert res.e_r.max() <= tol
    assert np.abs(res.e_phi).max() <= tol
    assert res.fallbacks == 0


def test_weighted_zero_error_is_exact_for_the_ltv_and_sqp_paths() -> None:
    robot = volksbot()
    ref = circle(1.0, 0.2, heading=0.3, heading_rate=0.4)
    s = ref(0.0)
    for variant in ("ltv", "nonlinear"):
        for priority in PRIORITIES:
            c = make_controller("mpc", robot, priority=priority, variant=variant,
                                rate_weight=0.0, horizon=10)
            res = simulate(robot, c, ref, (s.r[0], s.r[1], s.phi), 0.5)
            # The SQP stops at its QP solver's accuracy, the LTV path solves its KKT exactly.
            tol = 1e-9 if variant == "ltv" else 3e-5
            assert max(res.e_r.max(), np.abs(res.e_phi).max()) <= tol


# ------------------------------------------------------------ variants agreeing
def test_ltv_and_nonlinear_agree_near_the_reference_to_second_order() -> None:
    """One linearisation about the feed-forward plan: the command differs by O(d^2)."""
    robot = volksbot()
    ref = paper_reference()
    gaps = []
    for d in (2e-2, 4e-2):
        pose = (1.0 - d, d, -d)
        q = {}
        for variant, solver in VARIANTS:
            opts = {"max_iter": 50} if solver == "sqpmethod" else {}
            c = make_controller("mpc", robot, variant=variant, solver=solver,
                                solver_options=opts, period=0.01)
            q[solver] = c.command(0.0, pose, ref)
        gaps.append(float(np.max(np.abs(q["osqp"] - q["sqpmethod"]))))
        # The two nonlinear solvers solve the same NLP.
        # IPOPT stops at its barrier tolerance (about 4e-5 of the command here).
        assert np.max(np.abs(q["ipopt"] - q["sqpmethod"])) <= 3e-4
    assert gaps[0] <= 3e-3  # of commands of about 3.4 rad/s
    assert 3.0 < gaps[1] / gaps[0] < 5.0


def test_ltv_and_nonlinear_closed_loops_agree_on_the_paper_start() -> None:
    robot = volksbot()
    out = {}
    for variant in ("ltv", "nonlinear"):
        c = make_controller("mpc", robot, variant=variant, horizon=10)
        out[variant] = simulate(robot, c, paper_reference(), PAPER_POSE0, 1.0)
    assert np.max(np.abs(out["ltv"].e_r - out["nonlinear"].e_r)) <= 5e-3
    assert np.max(np.abs(out["ltv"].e_phi - out["nonlinear"].e_phi)) <= 5e-3


# -------------------------------------------------------------------- priorities
@pytest.mark.parametrize(("variant", "solver"), VARIANTS)
@pytest.mark.parametrize("priority", PRIORITIES)
@pytest.mark.parametrize("pose", [PAPER_POSE0, (0.3, -0.8, 2.5)])
@pytest.mark.parametrize("weight", [10.0, 1000.0])
def test_lexicographic_high_priority_cost_not_above_weighted(variant: str, solver: str,
                                                             priority: str,
                                                             pose: tuple[float, float, float],
                                                             weight: float) -> None:
    """Same problem, both modes: strict priority never does worse on the high-priority task.

    "Never worse" up to the lexicographic mode's stated tolerance: its
    high-priority cost may exceed the optimum ``J*`` by ``tol J* + atol``, so
    when the weighted mode is itself that close to ``J*`` (weight 1000 on a
    problem where the tasks hardly conflict) the comparison holds to that
    slack; with weight 10 the weighted mode is clearly worse and ``<=`` is strict.
    """
    robot = volksbot()
    ref = paper_reference()
    plans: dict[str, Plan] = {}
    tol = 1e-6
    # Converged nonlinear solves (the real-time default stops the SQP after 5 iterations).
    opts = {"max_iter": 300} if solver == "sqpmethod" else {}
    for mode in MODES:
        c = make_controller("mpc", robot, priority=priority, variant=variant, solver=solver,
                            priority_mode=mode, priority_weight=weight, lexicographic_tol=tol,
                            solver_options=opts, period=0.01)
        c.command(0.0, pose, ref)
        assert c.last_plan is not None and c.last_plan.ok
        plans[mode] = c.last_plan
    high = priority
    low = "heading" if priority == "position" else "position"
    lex, wei = plans["lexicographic"], plans["weighted"]
    j1 = (lex.high_bound - LEXICOGRAPHIC_ATOL) / (1.0 + tol)  # stage 1's optimum
    assert lex.costs[high] <= lex.high_bound * (1 + 1e-12)
    if weight == 10.0:
        assert lex.costs[high] < wei.costs[high]
        assert lex.costs[low] >= wei.costs[low] * (1 - 1e-9)  # the low-priority task pays
    else:
        assert lex.costs[high] <= wei.costs[high] + tol * j1 + LEXICOGRAPHIC_ATOL


def test_priorities_decide_which_task_converges_first() -> None:
    robot = volksbot()
    for priority in PRIORITIES:
        c = make_controller("mpc", robot, priority=priority)
        res = simulate(robot, c, paper_reference(), PAPER_POSE0, 12.0)
        from qpguide import compute_metrics

        assert compute_metrics(res).first == priority


# --------------------------------------------------------------------- fallbacks
def test_failed_solve_uses_the_shifted_plan_then_exact() -> None:
    robot = volksbot()
    ref = paper_reference()
    c = MPCGuidance(robot, horizon=5, step=0.1, period=0.01)
    c.command(0.0, PAPER_POSE0, ref)
    plan = c.last_plan
    assert plan is not None
    nan = np.full((5, 3), np.nan)

    def fail(request: object) -> Plan:
        return Plan(False, "forced failure", nan, nan)

    c.backend.solve = fail  # type: ignore[method-assign]
    with pytest.warns(SolverFallbackWarning, match="forced failure"):
        q1 = c.command(0.05, PAPER_POSE0, ref)
    # t = 0.05 s lies in the second interval [0.01, 0.11) of the plan.
    np.testing.assert_allclose(q1, robot.J @ plan.twists[1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once per run only
        q2 = c.command(0.35, PAPER_POSE0, ref)
        np.testing.assert_allclose(q2, robot.J @ plan.twists[4])
        # Past the plan's end (0.41 s): the "exact" controller.
        q3 = c.command(0.5, PAPER_POSE0, ref)
    exact = make_controller("exact", robot).command(0.5, PAPER_POSE0, ref)
    np.testing.assert_allclose(q3, exact)
    assert c.fallbacks == 3
    c.reset()
    assert c.fallbacks == 0 and c.last_plan is None


@pytest.mark.parametrize("variant", ["ltv", "nonlinear"])
def test_time_budget_exceeded_falls_back_and_is_counted(variant: str) -> None:
    robot = volksbot()
    c = make_controller("mpc", robot, variant=variant, time_budget=1e-9, horizon=5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(robot, c, paper_reference(), PAPER_POSE0, 0.2)
    assert res.fallbacks == 20
    assert sum(issubclass(w.category, SolverFallbackWarning) for w in caught) == 1
    assert np.all(np.abs(res.qdot_cmd) <= robot.qdot_max)
    assert res.e_r[-1] < res.e_r[0]  # "exact" still tracks


# ----------------------------------------------------------------------- options
def test_options_are_validated() -> None:
    robot = volksbot()
    with pytest.raises(TypeError, match="horizn"):
        make_controller("mpc", robot, horizn=10)
    bad = [dict(horizon=0), dict(step=-0.1), dict(variant="linear"),
           dict(priority_mode="strict"), dict(solver="ipopt"), dict(a_max=-1.0),
           dict(a_max=[1.0, 2.0]), dict(time_budget=0.0), dict(rate_weight=-1.0),
           dict(codegen=True), dict(variant="nonlinear", solver="osqp")]
    for opts in bad:
        with pytest.raises(ValueError, match=next(iter(opts)) if "solver" not in opts
                           or "variant" not in opts else "solver"):
            make_controller("mpc", robot, **opts)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="hessian_approximation"):
        make_controller("mpc", robot, variant="nonlinear", period=0.01,
                        solver_options={"hessian_approximation": "bfgs"})
    # A period of its own that contradicts the loop's is refused, not silently used.
    c = make_controller("mpc", robot, period=0.01, horizon=5)
    with pytest.raises(qpguide.OptionError, match="period=0.05"):
        simulate(robot, c, paper_reference(), PAPER_POSE0, 0.1, 0.05)
    with pytest.raises(qpguide.OptionError, match="start_run"):
        make_controller("mpc", robot, horizon=5).command(0.0, PAPER_POSE0, paper_reference())


def test_run_is_reproducible_and_described() -> None:
    robot = youbot()
    c = make_controller("mpc", robot, priority="heading", horizon=8, a_max=30.0)
    a = simulate(robot, c, paper_reference(), PAPER_POSE0, 0.5)
    b = simulate(robot, c, paper_reference(), PAPER_POSE0, 0.5)
    np.testing.assert_array_equal(a.qdot_cmd, b.qdot_cmd)
    opts = a.meta["controller_options"]
    assert opts["horizon"] == 8 and opts["variant"] == "ltv" and opts["a_max"] == [30.0] * 4
    assert a.meta["controller"] == "mpc" and a.meta["priority"] == "heading"
    assert math.isfinite(a.e_r[-1])


@pytest.mark.slow
def test_codegen_gives_the_same_commands_and_is_cached(tmp_path: object,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled NLP solves the same problem; the second build loads the cached library."""
    from qpguide.guidance.mpc.codegen import cache_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    robot = volksbot()
    plain = make_controller("mpc", robot, variant="nonlinear", horizon=8, period=0.01)
    compiled = make_controller("mpc", robot, variant="nonlinear", horizon=8, codegen=True,
                               period=0.01)
    libs = sorted(cache_dir().glob("*.so"))
    assert len(libs) == 1 and str(tmp_path) in str(libs[0])
    stamp = libs[0].stat().st_mtime_ns
    a = simulate(robot, plain, paper_reference(), PAPER_POSE0, 0.3)
    b = simulate(robot, compiled, paper_reference(), PAPER_POSE0, 0.3)
    np.testing.assert_allclose(a.qdot_cmd, b.qdot_cmd, rtol=0, atol=1e-9)
    make_controller("mpc", robot, variant="nonlinear", horizon=8, codegen=True, period=0.01)
    assert sorted(cache_dir().glob("*.so")) == libs
    assert libs[0].stat().st_mtime_ns == stamp


def test_an_active_set_solve_that_misses_its_kkt_system_is_refused(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The exact answer is accepted only if it solves its KKT system, not merely if it is
    feasible with multipliers of the right signs.

    A factorisation can go wrong (SuperLU reported "On entry to DTRSV parameter number 6 had
    an illegal value" on some) and still return finite numbers; an error in the equality
    multipliers would pass every other check.
    """
    from qpguide.guidance.mpc.ltv import active_set

    robot = volksbot()
    law = make_controller("mpc", robot, horizon=5, period=0.01)
    law.start_run(0.01)
    ref = paper_reference()
    s = ref(0.0)
    law.command(0.0, (s.r[0], s.r[1], s.phi), ref)  # on the reference: nothing saturates
    solver = law.backend
    qp = solver.last_qp()  # type: ignore[union-attr]
    none = np.zeros(qp.l.size, dtype=bool)
    args = (solver.patterns, qp.P.data, qp.q, qp.A.data, qp.l, qp.u,  # type: ignore[union-attr]
            none, none, None)
    assert active_set.active_set_solution(*args) is not None
    n_z, n_eq = law.problem.n_z, solver.patterns.n_eq  # type: ignore[union-attr]
    solve = active_set.kkt_solve

    def wrong(patterns: object, values: np.ndarray, rhs: np.ndarray,
              active: object = None, superlu: bool = True) -> np.ndarray | None:
        """A factorisation whose solve is finite but off in the equality multipliers."""
        sol = solve(patterns, values, rhs, active, superlu)  # type: ignore[arg-type]
        assert sol is not None
        # 100 times the residual accepted; no other check looks at these multipliers.
        sol[n_z:n_z + n_eq] += 1e-6 * (1.0 + np.abs(rhs).max())
        return sol

    monkeypatch.setattr(active_set, "kkt_solve", wrong)
    assert active_set.active_set_solution(*args) is None
