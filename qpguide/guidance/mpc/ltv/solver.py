"""The linear time-varying MPC: one QP per step on fixed patterns (:mod:`.patterns`).

The exact step is linearised about the nominal twists ``ubar_k`` (the previous
plan shifted to now, else the feed-forward plan) and the poses ``xbar_k`` they
reach from the measured pose, ``x_{k+1} = xbar_{k+1} + A_k (x_k - xbar_k) +
B_k (u_k - ubar_k)``; the dynamics' curvature enters ``P`` (:mod:`.curvature`).
The KKT system of the previous solution's active set is solved first
(:mod:`.active_set`); a feasible solution with multipliers of the right signs
is the optimum and OSQP is skipped (99 % of the solves on the paper start).
Else OSQP's solution is replaced by the exact one of its own active set, or
DAQP's. Lexicographic mode: stage 1 minimises ``J_high`` (plus
:data:`~..problem.STAGE1_REGULARISATION` times the rest) in its own OSQP
workspace, stage 2 goes through :mod:`..lexicographic`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError, SolverError
from qpguide.guidance.mpc.discretisation import (
    JACOBIAN_SERIES_THRESHOLD,
    SERIES_THRESHOLD,
    Linearisation,
    linearise,
)
from qpguide.guidance.mpc.lexicographic import search_multiplier
from qpguide.guidance.mpc.ltv import compiled
from qpguide.guidance.mpc.ltv.active_set import (
    SHORTCUT_CORRECTIONS,
    ActiveSetResult,
    active_scale,
    active_set_solution,
)
from qpguide.guidance.mpc.ltv.condensed import condensed_solve, daqp_settings
from qpguide.guidance.mpc.ltv.curvature import curvature_values
from qpguide.guidance.mpc.ltv.patterns import QPPatterns
from qpguide.guidance.mpc.ltv.workspace import QPWorkspace
from qpguide.guidance.mpc.plan import Plan, SolveRequest
from qpguide.guidance.mpc.problem import (
    GROUPS,
    LEXICOGRAPHIC_ATOL,
    STAGE1_REGULARISATION,
    MPCProblem,
)
from qpguide.limits import solver_bounds

__all__ = ["LTVSolver", "QPData", "OSQP_SETTINGS"]

Array = NDArray[np.float64]
Index = NDArray[np.bool_]

OSQP_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 4000,
    "polishing": True,
    "polish_refine_iter": 3,
    "warm_starting": True,
    "adaptive_rho": True,
    "check_termination": 5,
    "verbose": False,
}
"""OSQP settings of the LTV MPC; override any of them with ``solver_options``."""

_SOLVED = (osqp.SolverStatus.OSQP_SOLVED,)


@dataclass(frozen=True)
class QPData:
    """One assembled QP ``min 1/2 z'Pz + q'z  s.t.  l <= A z <= u`` (P upper triangle)."""

    P: sp.csc_matrix
    q: Array
    A: sp.csc_matrix
    l: Array
    u: Array


class LTVSolver:
    """LTV backend of the MPC (module docstring).

    ``settings``: OSQP settings overriding :data:`OSQP_SETTINGS` (DAQP settings
    with ``qp="daqp"``, the condensed QP of :mod:`.condensed`), and four
    switches: ``refine``, ``curvature``, ``shortcut`` (default True: replace
    OSQP's solution by the exact one of its active set; the dynamics' curvature
    in ``P``; try the previous active set before OSQP) and ``compiled``
    (:mod:`.compiled`; default: whether numba is installed).
    """

    def __init__(self, problem: MPCProblem, mode: str = "weighted",
                 lexicographic_tol: float = 1e-3, settings: dict[str, Any] | None = None,
                 qp: str = "osqp") -> None:
        self.problem = problem
        self.condensed = validate.choice("qp", qp, ("osqp", "daqp")) == "daqp"
        settings = dict(settings or {})
        self.refine = validate.boolean("solver_options.refine", settings.pop("refine", True))
        self.curvature = validate.boolean("solver_options.curvature",
                                          settings.pop("curvature", True))
        self.shortcut = validate.boolean("solver_options.shortcut",
                                         settings.pop("shortcut", True))
        self.compiled = validate.boolean("solver_options.compiled",
                                         settings.pop("compiled", compiled.available()))
        if self.compiled and not compiled.available():
            raise OptionError("solver_options.compiled: numba is not importable here "
                              "(pip install numba, a dependency of qpguide) or drop "
                              "compiled=True")
        self.preview_plan = self._preview_plan if self.compiled else None
        """:meth:`MPCProblem.preview`'s compiled ``plan``, or None."""
        self.shifted_plan = compiled.shifted_plan if self.compiled else None
        """The compiled shift of the previous plan to the new grid times, or None."""
        self.refined = 0
        """Number of OSQP solutions replaced by the exact active-set solution."""
        self.shortcuts = 0
        """Number of QP solves answered by a guessed active set, without OSQP."""
        self.dense_solves = 0
        """Number of QP solves answered by DAQP's dense solve (:meth:`_dense_solve`)."""
        self.mode = mode
        self.tol = lexicographic_tol
        self.daqp_settings = daqp_settings(settings) if self.condensed else {}
        self.settings = {**OSQP_SETTINGS, **({} if self.condensed else settings)}
        self.patterns = QPPatterns(problem)
        pb = problem
        eps = STAGE1_REGULARISATION
        self._w1 = {pb.high: 1.0, pb.low: eps, "rate": eps}
        n_eq = self.patterns.n_eq
        self._dynamics_rows = np.arange(n_eq + pb.n_constraints) < n_eq
        # The rows with lo == hi: the dynamics, and the decoupled rows that pin a part of the
        # twist (set every step).
        self._equality = self._dynamics_rows
        self._P_curv: Array | None = None
        self._q_curv: Array | None = None  # C zbar of the curvature term
        # The gradient maps and the residual matrices of the groups, stacked: one product
        # per step gives every group's part (the rows are those of each group's own matrix).
        groups = self.patterns.gradient_maps
        self._G_all = sp.csr_matrix(sp.vstack([groups[g] for g in GROUPS]))
        self._S_all = sp.csr_matrix(sp.vstack([pb.S[g] for g in GROUPS]))
        self._U_all = sp.csr_matrix(sp.vstack([pb.U[g] for g in GROUPS]))
        n_res = np.cumsum([0] + [pb.S[g].shape[0] for g in GROUPS])
        self._res_slices = {g: slice(int(n_res[i]), int(n_res[i + 1]))
                            for i, g in enumerate(GROUPS)}
        self._Gp_all = np.zeros(len(GROUPS) * pb.n_z)
        self._Up = np.zeros(int(n_res[-1]))
        self._group = {g: i for i, g in enumerate(GROUPS)}
        self._P_groups = np.vstack([self.patterns.P_group_values[g] for g in GROUPS])
        self._none = np.empty(0)
        self._lin: Linearisation | None = None
        H = pb.horizon
        # traj, A, B, terms of compiled.step_qp_data, written every step (A and B stay zero
        # off their patterns); _step holds them when this step was compiled.
        self._step_arrays = (np.empty((H + 1, 3)), np.zeros((H, 3, 3)), np.zeros((H, 3, 3)),
                             np.empty((12, H)))
        self._step: tuple[Array, Array, Array, Array] | None = None
        self._new_workspaces()
        self.mu = problem.priority_weight
        """Lexicographic mode: the multiplier of the last stage 2 (the next one starts there)."""

    def _new_workspaces(self) -> None:
        # Weighted / stage 2 (P changes with mu) and, lexicographic only, stage 1 (P fixed).
        self._qp = QPWorkspace(self.patterns, self.settings,
                               self._p_values(self.problem.weighted()))
        self._qp1 = (QPWorkspace(self.patterns, self.settings, self._p_values(self._w1))
                     if self.mode == "lexicographic" else None)

    def reset(self) -> None:
        """Forget warm starts: multiplier, curvature, and OSQP's own iterates (new workspaces)."""
        self.mu = self.problem.priority_weight
        self._P_curv = None
        self._q_curv = None
        self._new_workspaces()

    def _preview_plan(self, r: Array, phid: Array, phi0: float, h: Array, rdot: Array,
                      phidot: Array) -> tuple[Array, Array, bool]:
        """:func:`.compiled.preview_plan` (the preview's ``plan``)."""
        out: tuple[Array, Array, bool] = compiled.preview_plan(r, phid, phi0, h, rdot, phidot,
                                                               SERIES_THRESHOLD)
        return out

    def _p_values(self, weights: dict[str, float]) -> Array:
        vals = _weighted_sum(self.patterns.P_group_values, weights)
        return vals + self._P_curv if self._P_curv is not None else vals

    def _set_parameters(self, p: Array) -> None:
        """Keep ``G_g p`` and ``U_g p`` of every group for the solves of this step."""
        self._p = p
        self._Gp_all = self._times(self._G_all, p)
        self._Up = self._times(self._U_all, p)

    def _cost_values(self, weights: dict[str, float], p: Array) -> tuple[Array, Array]:
        """``P``'s values and ``q`` of the weighted cost (:meth:`_p_values`, :meth:`_q`)."""
        if not self.compiled or len(weights) != 3:
            return self._p_values(weights), self._q(weights, p)
        if p is not self._p:
            self._set_parameters(p)
        (g0, w0), (g1, w1), (g2, w2) = weights.items()
        group = self._group
        q_curv = self._none if self._q_curv is None else self._q_curv
        P_curv = self._none if self._P_curv is None else self._P_curv
        out: tuple[Array, Array] = compiled.cost_values(
            self._Gp_all, self._P_groups, group[g0], group[g1], group[g2], float(w0),
            float(w1), float(w2), q_curv, P_curv)
        return out

    def _times(self, M: sp.csr_matrix, x: Array) -> Array:
        """``M x`` (compiled: the same sums in the same order)."""
        if self.compiled:
            out: Array = compiled.csr_times(M.indptr, M.indices, M.data, x)
            return out
        out = M @ x
        return out

    def _q(self, weights: dict[str, float], p: Array) -> Array:
        if p is not self._p:
            self._set_parameters(p)
        n = self.problem.n_z
        q = _weighted_sum({g: self._Gp_all[i * n:(i + 1) * n] for i, g in enumerate(GROUPS)},
                          weights)
        if self._q_curv is not None:
            # The curvature term is 1/2 (z - zbar)' C (z - zbar) about the nominal zbar.
            q = q - self._q_curv
        return q

    def _costs(self, z: Array, Up: Array | None = None) -> dict[str, float]:
        """``J_g = |S_g z + U_g p|^2`` of every group (``Up``: ``U_g p``, default this step's)."""
        r = self._times(self._S_all, z) + (self._Up if Up is None else Up)
        return {g: float(r[sl] @ r[sl]) for g, sl in self._res_slices.items()}

    def last_qp(self) -> QPData:
        """The weighted QP of the last solve, as OSQP saw it (for benchmarks and tests)."""
        weights = self.problem.weighted()
        P = self.patterns.P_pattern.copy()
        P.data = self._p_values(weights)
        A = self.patterns.A_pattern.copy()
        A.data = self._Ax
        lo, hi = self._bounds
        return QPData(P, self._q(weights, self._p), A, lo, hi)

    def solve(self, request: SolveRequest) -> Plan:
        pb = self.problem
        t0 = time.perf_counter()
        h = pb.intervals
        ubar = request.guess
        Ax: Array | None = None
        if self.compiled:
            # This step's trajectory, Jacobians and curvature terms, in arrays kept for it.
            traj, A, B, terms = self._step_arrays
            lo, hi, x_ws, Ax = compiled.step_qp_data(
                np.asarray(request.pose, dtype=float), np.ascontiguousarray(ubar, dtype=float),
                h, self.patterns.A_perm, self.patterns.constraint_values, SERIES_THRESHOLD,
                JACOBIAN_SERIES_THRESHOLD, request.lo, request.hi, traj, A, B, terms)
            self._step, self._lin = self._step_arrays, None
            starts = traj[:-1]
        else:
            lin = linearise(request.pose, ubar, h, curvature=self.curvature)
            self._step, self._lin = None, lin
            xbar, starts, A, B = lin.poses, lin.starts, lin.A, lin.B
            # d_k = xbar_{k+1} - A_k xbar_k - B_k ubar_k (the A_0 x_0 term moves to the left
            # side as data: x_0 = xbar_0 is fixed, so for k = 0 d_0 = xbar_1 - B_0 ubar_0).
            d = xbar - np.einsum("kij,kj->ki", B, ubar)
            d[1:] -= np.einsum("kij,kj->ki", A[1:], xbar[:-1])
            deq = d.ravel()
            lo = np.concatenate([deq, request.lo])
            hi = np.concatenate([deq, request.hi])
            x_ws = pb.join(xbar, ubar)
        coefficients = None
        if pb.decoupled:
            if request.preview is None:
                raise SolverError("decoupled MPC: the solve request carries no preview (a "
                                  "decoupled problem needs the reference preview)")
            rows = pb.decoupled_rows(starts, request.preview)
            coefficients = rows.coefficients
            off = self.patterns.n_eq + pb.decoupled_offset
            lo[off:], hi[off:] = rows.lo, rows.hi
            self._equality = self._dynamics_rows | (lo == hi)
            Ax = None
        if Ax is None:
            Ax = self.patterns.A_values(A, B, coefficients)
        self._z_nominal = x_ws
        p = request.p
        self._set_parameters(p)
        limit = request.time_limit
        if self.mode == "weighted":
            self._load(self._qp, Ax, lo, hi)
            # Primal warm start from the nominal; OSQP keeps the previous duals itself.
            self._qp.warm_start(x=x_ws)
            res, status = self._run(self._qp, pb.weighted(), p, limit, t0, False)
            return self._plan(res, status, res.info.iter if res is not None else 0, 1)
        return self._solve_lexicographic(p, Ax, lo, hi, x_ws, limit, t0)

    def _linearisation(self) -> Linearisation:
        """The linearisation of this step (built from the compiled step's arrays when asked)."""
        if self._lin is None:
            assert self._step is not None
            traj, A, B, terms = self._step
            self._lin = Linearisation(traj[1:], traj[:-1], A, B,
                                      tuple(terms) if self.curvature else None)
        return self._lin

    def _remaining(self, limit: float | None, t0: float) -> float | None:
        if limit is None:
            return None
        return limit - (time.perf_counter() - t0)

    def _run(self, ws: QPWorkspace, weights: dict[str, float], p: Array, limit: float | None,
             t0: float, new_P: bool) -> tuple[Any, str]:
        lam = ws.multipliers if self.curvature else None
        if lam is None:
            self._P_curv = self._q_curv = None
        else:
            if self.compiled:
                pat = self.patterns
                Pc, qc, ok = compiled.curvature_step(
                    self._step_arrays[3], lam, pat.curvature_slots, pat.curvature_take,
                    pat.curvature_index, pat.P_rows.size, self._z_nominal)
            if self.compiled and ok:
                self._P_curv, self._q_curv = Pc, qc
            else:  # (LAPACK's eigensolver failed in a block: numpy raises LinAlgError)
                self._P_curv, self._q_curv = curvature_values(self.patterns,
                                                              self._linearisation(), lam,
                                                              self._z_nominal)
        Pv, q = self._cost_values(weights, p)
        left = self._remaining(limit, t0)
        if left is not None and left <= 0:
            return None, "time budget exhausted"
        res: Any = self._condensed_solve(Pv, q) if self.condensed else self._shortcut(ws, Pv, q)
        if res is None and self.condensed:
            return None, "DAQP found no optimum of the condensed QP"
        if res is None:
            res = ws.solve(q, Pv if new_P or self.curvature else None,
                           lambda: self._remaining(limit, t0))
            if res is None:
                return None, "time budget exhausted"
            if res.info.status_val in _SOLVED and self.refine:
                if self._refine(res, Pv, q):
                    self.refined += 1
                else:
                    # No exact solution from OSQP's active set (a degenerate vertex whose
                    # corrections cycle): DAQP's, if that has one, else OSQP's answer.
                    dense = self._dense_solve(Pv, q, exact_only=True)
                    if dense is not None:
                        res = dense
            elif self.refine and _finite(res.x) and _finite(res.y) and self._refine(res, Pv, q):
                # OSQP stopped short ("solved inaccurate", iteration limit), but the
                # active set of its iterate has an exact solution that passes the KKT
                # checks: the optimum, whatever OSQP's status.
                self.refined += 1
                res = ActiveSetResult(res.x, res.y)
            elif res.info.status_val not in _SOLVED:
                dense = self._dense_solve(Pv, q)
                if dense is not None:
                    res = dense
        if res.info.status_val in _SOLVED:
            if self.compiled:
                ws.active = compiled.active_rows(res.y, self._equality)
            else:
                scale = active_scale(res.y)
                inequality = ~self._equality
                ws.active = ((res.y > scale) & inequality, (res.y < -scale) & inequality)
            if self.curvature:
                ws.multipliers = res.y[:self.patterns.n_eq].reshape(-1, 3).copy()
        return res, str(res.info.status)

    def _shortcut(self, ws: QPWorkspace, Pv: Array, q: Array) -> ActiveSetResult | None:
        """The exact optimum from the previous solution's active set (none at first), if right
        (``P`` is positive semi-definite); OSQP's queued data wait for its next solve."""
        if not self.shortcut:
            return None
        guess = ws.active
        if guess is None:  # first solve: the unsaturated active set
            none = np.zeros(self._bounds[0].size, dtype=bool)
            guess = (none, none)
        sol = self._exact(Pv, q, *guess)
        if sol is None:
            return None
        z, lam = sol
        self.shortcuts += 1
        ws.warm_start(x=z, y=lam)
        return ActiveSetResult(z, lam)

    def _condensed_solve(self, Pv: Array, q: Array) -> ActiveSetResult | None:
        """The QP solved in its condensed form by DAQP (:mod:`.condensed`), or None."""
        lo, hi = self._bounds
        lin = self._linearisation()
        out = condensed_solve(self.patterns, Pv, q, self._Ax, lo, hi, self._equality,
                              lin.A, lin.B, self.daqp_settings)
        return None if out is None else ActiveSetResult(*out)

    def _exact(self, Pv: Array, q: Array, upper: Index, lower: Index,
               scale: float | None = None) -> tuple[Array, Array] | None:
        """:func:`~.active_set.active_set_solution` of this step's QP from ``upper, lower``."""
        lo, hi = self._bounds
        return active_set_solution(self.patterns, Pv, q, self._Ax, lo, hi, upper, lower, scale,
                                   SHORTCUT_CORRECTIONS, equality=self._equality,
                                   compiled=self.compiled)

    def _exact_at(self, z: Array, tol: float, Pv: Array, q: Array) -> tuple[Array, Array] | None:
        """:meth:`_exact` from the inequality rows ``z`` holds at a bound, to ``tol (1 + |hi|)``."""
        lo, hi = self._bounds
        Az = self.patterns.A_times(self._Ax, z)
        tol_rows = tol * (1.0 + np.abs(hi))
        eq = self._equality
        return self._exact(Pv, q, (Az >= hi - tol_rows) & ~eq, (Az <= lo + tol_rows) & ~eq)

    def _refine(self, res: Any, Pv: Array, q: Array) -> int:
        """1 if OSQP's solution was replaced by the exact one of the rows its duals mark active,
        else of those its primal holds at a bound (at a degenerate vertex the duals may leave
        out an active row); else 0."""
        y = res.y
        scale = active_scale(y)
        eq = self._equality
        sol = self._exact(Pv, q, (y > scale) & ~eq, (y < -scale) & ~eq, scale)
        if sol is None and _finite(res.x):
            sol = self._exact_at(res.x, 10.0 * float(self.settings["eps_abs"]), Pv, q)
        if sol is None:
            return 0
        res.x, res.y = sol  # exact multipliers too (the curvature term uses them)
        return 1

    def _dense_solve(self, Pv: Array, q: Array, exact_only: bool = False
                     ) -> ActiveSetResult | None:
        """The QP solved densely by DAQP, when OSQP could not (its ADMM can stall at a condition
        number of 1e8); ``None`` if DAQP fails too, or with ``exact_only`` if its active set
        has no exact solution."""
        import daqp

        pat = self.patterns
        P = pat.P_pattern.copy()
        P.data = Pv
        H = (P + sp.triu(P, 1).T).toarray()
        A = pat.A_pattern.copy()
        A.data = self._Ax
        lo, hi = self._bounds
        sense = np.where(self._equality, 5, 0).astype(np.intc)  # 5: an equality (DAQP's flag)
        bl, bu = solver_bounds(lo, hi)
        x, _, flag, info = daqp.solve(H + 1e-12 * np.eye(H.shape[0]), q, A.toarray(), bu, bl,
                                      sense)
        if flag not in (1, 2) or not _finite(x):
            return None
        # Multipliers in this module's convention, from the exact solution of DAQP's active set
        # (read off the primal residuals): the curvature term and the next shortcut use them.
        z = np.asarray(x, dtype=float)
        sol = self._exact_at(z, 1e-9, Pv, q)
        if sol is None and exact_only:
            return None
        self.dense_solves += 1
        if sol is not None:
            return ActiveSetResult(*sol)
        return ActiveSetResult(z, np.zeros(lo.size))

    def _load(self, ws: QPWorkspace, Ax: Array, lo: Array, hi: Array) -> None:
        """Queue the constraint data for ``ws``'s next solve (and keep it for the exact solves)."""
        ws.pending = (Ax, lo, hi)
        self._Ax = Ax
        self._bounds = (lo, hi)

    def _plan(self, res: Any, status: str, iters: int, solves: int,
              bound: float = math.nan) -> Plan:
        pb = self.problem
        H = pb.horizon
        if res is None or res.info.status_val not in _SOLVED:
            nan = np.full((H, 3), np.nan)
            return Plan(False, status, nan, nan, {}, iters, solves, bound)
        z = res.x.copy()
        poses, twists = pb.split(z)
        Up = self._Up
        return Plan(True, status, twists, poses, _GroupCosts(lambda: self._costs(z, Up)), iters,
                    solves, bound)

    def _solve_lexicographic(self, p: Array, Ax: Array, lo: Array, hi: Array, x_ws: Array,
                             limit: float | None, t0: float) -> Plan:
        pb = self.problem
        hi_g, lo_g = pb.high, pb.low
        ws1 = self._qp1
        assert ws1 is not None
        self._load(ws1, Ax, lo, hi)
        ws1.warm_start(x=x_ws)
        res1, status1 = self._run(ws1, self._w1, p, limit, t0, False)
        if res1 is None or res1.info.status_val not in _SOLVED:
            return self._plan(None, f"stage 1: {status1}", 0, 1)
        iters = [int(res1.info.iter)]
        z1 = res1.x.copy()
        j_star = self._cost(hi_g, z1, p)
        bound = (1.0 + self.tol) * j_star + LEXICOGRAPHIC_ATOL
        ws = self._qp
        self._load(ws, Ax, lo, hi)
        ws.warm_start(x=z1)

        def scalarised(mu: float) -> tuple[Any, float] | None:
            res, _ = self._run(ws, {hi_g: mu, lo_g: 1.0, "rate": 1.0}, p, limit, t0, True)
            if res is None or res.info.status_val not in _SOLVED:
                return None
            iters.append(int(res.info.iter))
            return res, self._cost(hi_g, res.x, p)

        out = search_multiplier(scalarised, j_star, bound, self.mu)
        self.mu = out.mu
        if out.result is None:
            # No scalarised solve met the bound: stage 1's solution does.
            return self._plan(res1, "solved (stage 1)", sum(iters), 1 + out.evaluations, bound)
        return self._plan(out.result, "solved", sum(iters), 1 + out.evaluations, bound)

    def _cost(self, group: str, z: Array, p: Array) -> float:
        if p is not self._p:
            self._set_parameters(p)
        r = self.problem.S[group] @ z + self._Up[self._res_slices[group]]
        return float(r @ r)


class _GroupCosts(Mapping[str, float]):
    """``J_g`` of a plan's groups, by ``evaluate()`` when first read (the loop never reads)."""

    def __init__(self, evaluate: Callable[[], dict[str, float]]) -> None:
        self._evaluate: Callable[[], dict[str, float]] | None = evaluate
        self._values: dict[str, float] = {}

    def _evaluated(self) -> dict[str, float]:
        if self._evaluate is not None:
            self._values = self._evaluate()
            self._evaluate = None
        return self._values

    def __getitem__(self, group: str) -> float:
        return self._evaluated()[group]

    def __iter__(self) -> Iterator[str]:
        return iter(self._evaluated())

    def __len__(self) -> int:
        return len(self._evaluated())

    def __repr__(self) -> str:
        return repr(self._evaluated())


def _finite(a: Any) -> bool:
    return a is not None and bool(np.all(np.isfinite(a)))


def _weighted_sum(parts: dict[str, Any], weights: dict[str, float]) -> Array:
    out: Array | None = None
    for g, w in weights.items():
        term = w * parts[g]
        out = term if out is None else out + term
    assert out is not None
    return out
