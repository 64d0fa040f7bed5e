"""The MPC: time per step against the horizon, the SQP/OSQP investigation, warm starts.

Tables: the LTV MPC against a plain warm-started OSQP loop of the same problem
(:mod:`.mpc_plain`) and the condensed QP by DAQP, stepped in lockstep, with the cost of
the plain loop's eps 1e-6 answers; time per ``command`` for H = 10, 20, 40 on the paper
scenario, LTV and nonlinear paths; ``sqpmethod`` with OSQP under several settings
against IPOPT; whether warm starts take effect in OSQP and CasADi's ``conic("osqp")``;
(full run only) the nonlinear MPC with and without C code generation.
"""

from __future__ import annotations

import math
import os
import re
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from scipy.integrate import trapezoid

from qpguide.bench.mpc_plain import ExactQP, PlainOSQPMPC
from qpguide.bench.timing import MODELS, PAPER_POSE0, Load
from qpguide.errors import SolverFallbackWarning
from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.ltv import LTVSolver
from qpguide.guidance.mpc.nonlinear import NonlinearSolver
from qpguide.guidance.mpc.plan import Plan, SolveRequest
from qpguide.references import circle
from qpguide.robot.kinematics import integrate_pose
from qpguide.robot.loader import load_robot
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

HORIZONS = (10, 20, 40)
PLAIN_HORIZONS = (5, 10, 20, 40, 80)


def _plain_comparison(quick: bool) -> str:
    """Table 0 (module docstring)."""
    robot = load_robot(MODELS / "volksbot.toml")
    duration = 2.0 if quick else 10.0
    dt = 0.01
    n = int(round(duration / dt))
    ref = circle(1.0, 0.2)
    Jp = robot.J_pinv
    rows = []
    priorities = ("position",) if quick else ("position", "heading")
    clock = time.thread_time  # CPU time of this thread: the other processes' share is not in it
    load = Load()
    for priority in priorities:
        for H in PLAIN_HORIZONS:
            mpc = MPCGuidance(robot, priority=priority, horizon=H, period=dt)
            dense = MPCGuidance(robot, priority=priority, horizon=H, period=dt, solver="daqp")
            plain = PlainOSQPMPC(robot, priority=priority, horizon=H, period=dt)
            exact = ExactQP(plain)
            laws: tuple[Any, ...] = (mpc, plain, dense)
            for law in laws:
                law.start_run(dt)
            poses = [PAPER_POSE0, PAPER_POSE0, PAPER_POSE0]
            times = np.empty((3, n))
            err = np.empty((3, n + 1))
            err_phi = np.empty((3, n + 1))
            dq = np.empty(n)
            iters = np.empty(n)
            with warnings.catch_warnings(action="ignore", category=SolverFallbackWarning):
                for k in range(n + 1):
                    t = k * dt
                    s = ref(t)
                    for i, x in enumerate(poses):
                        err[i, k] = math.hypot(s.r[0] - x[0], s.r[1] - x[1])
                        err_phi[i, k] = abs(math.remainder(s.phi - x[2], 2 * math.pi))
                    if k == n:
                        break
                    # Rotate who goes first, so that none always finds the caches warm.
                    qs: list[Any] = [None, None, None]
                    for j in range(3):
                        i = (k + j) % 3
                        c0 = clock()
                        qs[i] = laws[i].command(t, poses[i], ref)
                        times[i, k] = clock() - c0
                    iters[k] = plain.last_result.info.iter
                    # The exact optimum of the very QP the plain loop solved.
                    u0 = exact.first_twist()
                    dq[k] = (math.nan if u0 is None or plain.last_result.info.status_val != 1
                             else float(np.max(np.abs(robot.J @ (plain.last_result.x[
                                 3 * H:3 * H + 3] - u0)))))
                    for i in range(3):
                        vx, vy, w = (float(v) for v in Jp @ qs[i])
                        poses[i] = integrate_pose(*poses[i], vx, vy, w, dt)
            med = np.median(times, axis=1)
            rows.append([priority, str(H), f"{med[0] * 1e3:.3f}", f"{med[1] * 1e3:.3f}",
                         f"{med[2] * 1e3:.3f}", f"{med[0] / med[1]:.2f}x",
                         f"{med[0] / med[2]:.2f}x",
                         f"{np.percentile(times[0], 90) * 1e3:.3f}",
                         f"{np.percentile(times[1], 90) * 1e3:.3f}",
                         f"{np.median(iters):.0f}",
                         f"{np.nanmedian(dq):.1e} / {np.nanmax(dq):.1e}",
                         f"{np.max(np.abs(err[2] - err[0])):.1e}",
                         f"{err[0, n]:.1e} / {err[1, n]:.1e}",
                         f"{_iae(err[0], dt):.4f} / {_iae(err[1], dt):.4f}",
                         f"{_iae(err_phi[0], dt):.4f} / {_iae(err_phi[1], dt):.4f}",
                         f"{mpc.fallbacks} / {plain.failures} / {dense.fallbacks} / "
                         f"{exact.failures}"])
    head = [f"LTV MPC vs plain OSQP loop vs condensed DAQP (volksbot, paper start, "
            f"{duration:.0f} s at 100 Hz, CPU time per command, lockstep; {load.report()})",
            "H", "mpc median [ms]", "plain median [ms]", "daqp median [ms]", "mpc / plain",
            "mpc / daqp", "mpc p90 [ms]", "plain p90 [ms]", "plain OSQP iters",
            "|J (u0_osqp - u0_exact)| same QP, median / max [rad/s]",
            "max |e_r daqp - e_r exact| [m]",
            "final e_r exact / plain [m]", "IAE_r exact / plain", "IAE_phi exact / plain",
            "fallbacks mpc / plain / daqp / exact not found"]
    return format_table(head, rows)


def _iae(e: Any, dt: float) -> float:
    return float(trapezoid(np.abs(e), dx=dt))


def _step_times(quick: bool) -> str:
    robot = load_robot(MODELS / "volksbot.toml")
    duration = 1.5 if quick else 10.0
    paths = [("LTV / OSQP", dict(variant="ltv")),
             ("LTV / OSQP, lexicographic", dict(variant="ltv", priority_mode="lexicographic")),
             ("nonlinear / sqpmethod+OSQP", dict(variant="nonlinear", solver="sqpmethod")),
             ("nonlinear / IPOPT", dict(variant="nonlinear", solver="ipopt"))]
    rows = []
    for label, opts in paths:
        medians = {}
        for H in HORIZONS:
            c = MPCGuidance(robot, horizon=H, period=0.01, **opts)  # type: ignore[arg-type]
            with warnings.catch_warnings(action="ignore", category=SolverFallbackWarning):
                res = simulate(robot, c, circle(1.0, 0.2), PAPER_POSE0, duration, 0.01)
            st = res.solve_time
            sat = res.saturated
            medians[H] = float(np.median(st))
            rows.append([f"{label}, H={H}", f"{np.median(st) * 1e3:.3f}",
                         f"{np.percentile(st, 99) * 1e3:.3f}",
                         f"{np.median(st[sat]) * 1e3:.3f}" if sat.any() else "-",
                         f"{np.median(st[~sat]) * 1e3:.3f}" if (~sat).any() else "-",
                         str(res.fallbacks)])
        growth = medians[40] / medians[10]
        rows.append([f"  {label}: median(H=40) / median(H=10)", f"{growth:.2f}x", "", "", "",
                     ""])
    head = ["path (volksbot N=3, paper scenario, "
            f"{duration:.0f} s at 100 Hz)", "median [ms]", "p99 [ms]", "saturated [ms]",
            "unsaturated [ms]", "fallbacks"]
    return format_table(head, rows)


def _paper_requests(robot: Any, H: int, steps: int) -> Iterator[tuple[SolveRequest, Plan]]:
    """Closed loop under IPOPT; yields each step's request and IPOPT's plan."""
    lead = MPCGuidance(robot, variant="nonlinear", solver="ipopt", horizon=H, period=0.01)
    captured: list[tuple[SolveRequest, Plan]] = []
    assert lead.backend is not None
    solve = lead.backend.solve

    def spy(req: SolveRequest) -> Plan:
        plan = solve(req)
        captured.append((req, plan))
        return plan

    setattr(lead.backend, "solve", spy)  # noqa: B010 (instrument the backend in place)
    x = PAPER_POSE0
    ref = circle(1.0, 0.2)
    for k in range(steps):
        q = lead.command(0.01 * k, x, ref)
        vx, vy, w = (float(a) for a in robot.J_pinv @ q)
        x = integrate_pose(x[0], x[1], x[2], vx, vy, w, 0.01)
        yield captured[-1]


def _weighted_cost(plan: Plan, w: float) -> float:
    return w * plan.costs["position"] + plan.costs["heading"] + plan.costs["rate"]


def _sqp_study(quick: bool) -> str:
    robot = load_robot(MODELS / "volksbot.toml")
    H = 20
    steps = 20 if quick else 150
    quiet = {"osqp": {"verbose": False}}
    unscaled = {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polish": True,
                         "check_termination": 5, "scaling": 0}}
    configs: list[tuple[str, dict[str, Any]]] = [
        ("CasADi defaults: exact Hessian, OSQP eps 1e-3, check every 25",
         {"hessian_approximation": "exact", "max_iter": 50, "qpsol_options": quiet}),
        ("Gauss-Newton Hessian, OSQP defaults, <= 50 it.", {"max_iter": 50,
                                                            "qpsol_options": quiet}),
        ("Gauss-Newton, OSQP eps 1e-6 + polish, unscaled, <= 50 it.",
         {"max_iter": 50, "qpsol_options": unscaled}),
        ("Gauss-Newton, OSQP eps 1e-6 + polish, scaled, <= 50 it.", {"max_iter": 50}),
        ("same, <= 5 it. (default: real-time iteration)", {}),
    ]
    solvers: list[tuple[str, NonlinearSolver]] = []
    stats: list[list[tuple[float, int, bool, float, float, bool]]] = []
    for label, opts in configs:
        probe = MPCGuidance(robot, horizon=H, period=0.01)
        assert probe.problem is not None
        solvers.append((label, NonlinearSolver(probe.problem, "weighted", 1e-6, "sqpmethod",
                                               opts)))
        stats.append([])
    w = 1000.0
    with warnings.catch_warnings(action="ignore", category=SolverFallbackWarning):
        for req, ref_plan in _paper_requests(robot, H, steps):
            ref_cost = _weighted_cost(ref_plan, w)
            for (_, s), out in zip(solvers, stats, strict=True):
                with _captured_stdout():  # CasADi prints the failing QPs of the exact Hessian
                    t0 = time.perf_counter()
                    plan = s.solve(req)
                    dt = time.perf_counter() - t0
                converged = plan.ok and not plan.status.startswith("Maximum")
                gap = (_weighted_cost(plan, w) - ref_cost) / ref_cost if plan.ok else math.nan
                du = (float(np.max(np.abs(plan.twists[0] - ref_plan.twists[0])))
                      if plan.ok else math.nan)
                out.append((dt, plan.iterations, plan.ok, gap, du, converged))
    rows = []
    for (label, _), out in zip(solvers, stats, strict=True):
        a = np.array(out, dtype=float)
        ok = a[:, 2] > 0
        gaps = np.abs(a[ok, 3])
        rows.append([label, f"{np.median(a[:, 0]) * 1e3:.2f}", f"{np.median(a[:, 1]):.0f}",
                     f"{a[:, 5].mean() * 100:.0f} %", f"{ok.mean() * 100:.0f} %",
                     f"{np.median(gaps):.1e} / {np.max(gaps):.1e}" if ok.any() else "-",
                     f"{np.nanmax(a[ok, 4]):.1e}" if ok.any() else "-"])
    head = [f"sqpmethod + OSQP, H={H}, first {steps} steps of the paper run (saturated)",
            "median [ms]", "median iters", "converged", "usable",
            "cost gap to IPOPT (median / max)", "max |u_0 - u_0,IPOPT| [m/s]"]
    return format_table(head, rows)


@contextmanager
def _captured_stdout() -> Iterator[Callable[[], str]]:
    """Capture the C-level stdout and stderr (OSQP and CasADi print there, not via Python)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        text: list[str] = []
        try:
            yield lambda: "".join(text)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            for fd, keep in zip((1, 2), saved, strict=True):
                os.dup2(keep, fd)
                os.close(keep)
            tmp.seek(0)
            text.append(tmp.read().decode(errors="replace"))


def _warm_start_study() -> str:
    import casadi as ca
    import osqp
    import scipy.sparse as sp

    robot = load_robot(MODELS / "volksbot.toml")
    c = MPCGuidance(robot, horizon=20, period=0.01)
    c.command(0.0, PAPER_POSE0, circle(1.0, 0.2))  # a saturated LTV QP instance
    be = c.backend
    assert isinstance(be, LTVSolver)
    qp_data = be.last_qp()
    P, q, A, lo, hi = qp_data.P, qp_data.q, qp_data.A, qp_data.l, qp_data.u
    rows = []
    settings = dict(eps_abs=1e-6, eps_rel=1e-6, polishing=False, check_termination=1,
                    verbose=False, scaling=10)
    m = osqp.OSQP()
    m.setup(P, q, A, lo, hi, warm_starting=False, **settings)
    cold = m.solve(raise_error=False)
    m.update_settings(warm_starting=True)
    m.warm_start(x=cold.x, y=cold.y)
    both = m.solve(raise_error=False)
    m.warm_start(x=cold.x, y=np.zeros_like(cold.y))
    primal = m.solve(raise_error=False)
    rows.append(["OSQP's own API", str(cold.info.iter), str(primal.info.iter), "-",
                 str(both.info.iter)])
    # CasADi: same QP as a conic; x bounds free, all rows in A.
    Pf = (P + sp.triu(P, 1).T).toarray()
    Ad = A.toarray()
    qp = {"h": ca.sparsify(ca.DM(Pf)).sparsity(), "a": ca.sparsify(ca.DM(Ad)).sparsity()}
    counts: dict[str, list[int]] = {}
    for label, wp, wd in [("none", False, False), ("primal", True, False), ("dual", False, True),
                          ("both", True, True)]:
        args = dict(h=Pf, g=q, a=Ad, lba=lo, uba=hi)
        with _captured_stdout() as out:
            S = ca.conic("S", "osqp", qp, {"warm_start_primal": wp, "warm_start_dual": wd,
                                           "print_time": False,
                                           "osqp": {"eps_abs": 1e-6, "eps_rel": 1e-6,
                                                    "check_termination": 1, "verbose": True}})
            r = S(**args)
            S(**args, x0=r["x"], lam_a0=r["lam_a"], lam_x0=r["lam_x"])
        its = [int(v) for v in re.findall(r"number of iterations:\s+(\d+)", out())]
        counts[label] = its
    rows.append(["CasADi conic('osqp') 3.8", str(counts["none"][0]),
                 str(counts["primal"][1]), str(counts["dual"][1]), str(counts["both"][1])])
    head = ["OSQP iterations, LTV QP H=20 (saturated), eps 1e-6, re-solved from its solution",
            "cold", "warm: primal", "warm: dual", "warm: both"]
    return format_table(head, rows)


def _codegen_study() -> str:
    """Time per step with and without C code generation (compiled on first use, cached)."""
    robot = load_robot(MODELS / "volksbot.toml")
    rows = []
    for codegen in (False, True):
        t0 = time.perf_counter()
        c = MPCGuidance(robot, variant="nonlinear", horizon=20, codegen=codegen, period=0.01)
        build = time.perf_counter() - t0
        with warnings.catch_warnings(action="ignore", category=SolverFallbackWarning):
            res = simulate(robot, c, circle(1.0, 0.2), PAPER_POSE0, 10.0, 0.01)
        be = c.backend
        assert isinstance(be, NonlinearSolver)
        stats = be.solver_stats()
        funcs = sum(v for k, v in stats.items() if k.startswith("t_wall_nlp"))
        rows.append([f"sqpmethod+OSQP, H=20, codegen={codegen}", f"{build:.2f}",
                     f"{np.median(res.solve_time) * 1e3:.3f}",
                     f"{np.percentile(res.solve_time, 99) * 1e3:.3f}",
                     f"{funcs * 1e3:.3f}", f"{stats.get('t_wall_QP', math.nan) * 1e3:.3f}"])
    head = ["nonlinear MPC, paper scenario 10 s", "build [s]", "median [ms]", "p99 [ms]",
            "last step: functions [ms]", "last step: QPs [ms]"]
    return format_table(head, rows)


def run(quick: bool) -> str:
    load = Load()
    parts = [_plain_comparison(quick), _step_times(quick), _sqp_study(quick),
             _warm_start_study()]
    if not quick:
        parts.append(_codegen_study())
    parts.append(f"machine load over the mpc section: {load.report()}")
    return "\n\n".join(parts)
