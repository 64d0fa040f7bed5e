"""The linear time-varying MPC: one OSQP problem built once, updated every step.

The exact step is linearised about a nominal trajectory: the nominal twists
``ubar_k`` (the previous plan shifted to the current time, else the
reference's feed-forward plan) and the poses ``xbar_k`` they reach from the
measured pose (:func:`~qpguide.guidance.mpc.discretisation.rollout`), so the
nominal is dynamically exact and the linearisation error is second order in
the deviation from it::

    x_{k+1} = xbar_{k+1} + A_k (x_k - xbar_k) + B_k (u_k - ubar_k)

OSQP sees ``min 1/2 z' P z + q' z`` s.t. ``l <= [E_k; C] z <= u`` on a
sparsity fixed at construction; every step only the values change, through
OSQP's own ``update`` (no new setup): ``q``, ``l``, ``u``, the ``A_k``,
``B_k`` blocks, and ``P`` by the curvature term below. OSQP warm-starts from
the nominal (which satisfies the linearised dynamics exactly) and keeps its
previous duals.

Two measured defects of the plain LTV scheme, and their fixes:

* Chattering of the low-priority task under saturation (yaw rate flipping
  by 1.2 rad/s between steps under position priority on the paper start).
  With weights 1000 : 1 the optimiser exploits the linear model's
  ``dx+/dw``, whose sign flips with ``w`` (``sin(w h)/w`` is even in ``w``):
  the curvature the linearisation drops decides the low-priority input.
  Fix: ``P`` includes ``1/2 (z - zbar)' C (z - zbar)``, ``C`` the Hessian
  of ``-lambda' F`` on ``(phi_k, u_k)`` with the previous solve's dynamics
  multipliers, eigen-clipped per step to be positive semi-definite (one SQP
  step with a convexified exact Hessian). Measured: the flips drop to
  0.2 rad/s, as with the nonlinear MPC (0.15 rad/s).
* OSQP's termination test is relative to the largest terms, so with
  1000 : 1 weights its solutions leave errors in the low-priority
  directions, which the closed loop integrates (0.15 m drift in 2 s on a
  feasible reference). Fix: :meth:`LTVSolver._refine` solves the KKT system
  of OSQP's active set exactly.

Active-set shortcut. Before OSQP, :meth:`LTVSolver._shortcut` solves the
KKT system of the previous solution's active set (none at first), with up to
:data:`SHORTCUT_CORRECTIONS` primal-dual active-set corrections; a solution
that is feasible with multipliers of the right signs is the exact optimum of
the convex QP, and OSQP is skipped. Measured on the paper start (circle,
30 s): 99 % of the solves, weighted and lexicographic; closed loops identical
to OSQP followed by an exact refinement of every solve.

Lexicographic mode. Stage 1 minimises ``J_high`` (plus ``1e-6`` times the
rest, to make the optimum unique) in its own OSQP workspace. Stage 2
minimises ``J_low + J_rate`` subject to ``J_high <= (1 + tol) J_high* +
atol`` through the scalarised problems of :mod:`.lexicographic`, updating
only ``P`` and ``q`` of a second workspace between solves.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from qpguide.guidance.mpc.discretisation import (
    pose_step_curvature,
    pose_step_jacobians,
    rollout,
)
from qpguide.guidance.mpc.lexicographic import search_multiplier
from qpguide.guidance.mpc.plan import Plan, SolveRequest
from qpguide.guidance.mpc.problem import LEXICOGRAPHIC_ATOL, MPCProblem

__all__ = ["LTVSolver", "OSQP_SETTINGS", "SHORTCUT_CORRECTIONS", "STAGE1_REGULARISATION"]

Array = NDArray[np.float64]
Index = NDArray[Any]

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
"""OSQP settings of the LTV MPC; override any of them with the ``osqp`` option."""

STAGE1_REGULARISATION = 1e-6

"""Weight of the low-priority and rate costs in the lexicographic stage 1."""

SHORTCUT_CORRECTIONS = 3
"""Active-set corrections the shortcut may try before it gives the solve to OSQP."""

_SOLVED = (osqp.SolverStatus.OSQP_SOLVED,)


class LTVSolver:
    """OSQP backend of the MPC (see the module docstring).

    Parameters
    ----------
    problem : MPCProblem
    mode : {"weighted", "lexicographic"}
    lexicographic_tol : float
        Relative tolerance on the high-priority cost in stage 2.
    settings : dict, optional
        OSQP settings overriding :data:`OSQP_SETTINGS`, and two switches of
        this backend: ``refine`` (default True, :meth:`_refine`),
        ``curvature`` (default True, the dynamics' curvature in ``P``) and
        ``shortcut`` (default True, :meth:`_shortcut`).
    """

    def __init__(self, problem: MPCProblem, mode: str = "weighted",
                 lexicographic_tol: float = 1e-3, settings: dict[str, Any] | None = None
                 ) -> None:
        self.problem = problem
        settings = dict(settings or {})
        self.refine = bool(settings.pop("refine", True))
        """Replace OSQP's solution by the exact solution of its active set (:meth:`_refine`)."""
        self.curvature = bool(settings.pop("curvature", True))
        """Add the convexified curvature of the dynamics to ``P`` (module docstring)."""
        self.refined = 0
        """Number of OSQP solutions replaced by the exact active-set solution."""
        self.shortcut = bool(settings.pop("shortcut", True))
        """Try the previous / unsaturated active set before OSQP (:meth:`_shortcut`)."""
        self.shortcuts = 0
        """Number of QP solves answered by a guessed active set, without OSQP."""
        self.mode = mode
        self.tol = lexicographic_tol
        self.settings = {**OSQP_SETTINGS, **settings}
        pb = problem
        H = pb.horizon
        # ---- equality rows E z = d: x_{k+1} - A_k x_k - B_k u_k = d_k
        rows: list[Index] = []
        cols: list[Index] = []
        blk_r, blk_c = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        for k in range(H):  # identity on x_{k+1}
            rows.append(3 * k + np.arange(3))
            cols.append(pb.x_index(k + 1) + np.arange(3))
        for k in range(1, H):  # -A_k on x_k
            rows.append((3 * k + blk_r).ravel())
            cols.append((pb.x_index(k) + blk_c).ravel())
        for k in range(H):  # -B_k on u_k
            rows.append((3 * k + blk_r).ravel())
            cols.append((pb.u_index(k) + blk_c).ravel())
        Cc = pb.C.tocoo()
        rows.append(3 * H + Cc.row)
        cols.append(Cc.col)
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        self._n_eq = 3 * H
        self._c_vals = Cc.data.astype(float)
        ids = sp.coo_matrix((np.arange(1, r.size + 1, dtype=float), (r, c)),
                            shape=(3 * H + pb.n_constraints, pb.n_z)).tocsc()
        self._A_perm = ids.data.astype(np.int64) - 1
        self._A_pattern = ids
        # ---- cost: P on the union pattern of the groups (upper triangle)
        Hs = {g: pb.hessian({g: 1.0}) for g in ("position", "heading", "rate")}
        mask = np.triu((np.abs(Hs["position"]) + np.abs(Hs["heading"]) + np.abs(Hs["rate"])) > 0)
        mask |= np.eye(pb.n_z, dtype=bool)
        for k in range(H):
            iu = pb.u_index(k)
            idx = [iu, iu + 1, iu + 2] if k == 0 else [pb.x_index(k) + 2, iu, iu + 1, iu + 2]
            for a in idx:
                for b in idx:
                    if a <= b:
                        mask[a, b] = True
        pat = sp.csc_matrix(mask.astype(float))
        pat.sort_indices()
        pr = pat.indices
        pc = np.repeat(np.arange(pb.n_z), np.diff(pat.indptr))
        self._P_pattern = pat
        self._P_vals = {g: Hm[pr, pc] for g, Hm in Hs.items()}
        # Curvature of the dynamics (see the module docstring): 4x4 blocks on (phi_k, u_k).
        self._build_curvature(pr, pc)
        self._G = {g: pb.gradient_map({g: 1.0}) for g in ("position", "heading", "rate")}
        self._build_kkt_pattern(pr, pc)
        # Two OSQP workspaces: weighted / stage 2 (P changes with mu) and stage 1 (P fixed).
        eps = STAGE1_REGULARISATION
        self._w1 = {pb.high: 1.0, pb.low: eps, "rate": eps}
        self._qp = self._setup(pb.weighted())
        self._qp1 = self._setup(self._w1) if mode == "lexicographic" else None
        self.mu = problem.priority_weight
        """Lexicographic mode: the multiplier of the last stage 2 (the next one starts there)."""

    def _build_curvature(self, pr: Index, pc: Index) -> None:
        """Scatter of the 4x4 curvature blocks on ``(phi_k, u_k)`` into ``P``'s values."""
        pb = self.problem
        H = pb.horizon
        where = {(int(a), int(b)): i for i, (a, b) in enumerate(zip(pr, pc, strict=True))}
        rows, cols = [], []
        for k in range(H):
            iu = pb.u_index(k)
            idx = [-1, iu, iu + 1, iu + 2] if k == 0 else [pb.x_index(k) + 2, iu, iu + 1, iu + 2]
            for a in range(4):
                for b in range(4):
                    ia, ib = idx[a], idx[b]
                    if ia < 0 or ib < 0 or ia > ib:
                        continue
                    rows.append(where[(ia, ib)])
                    cols.append(16 * k + 4 * a + b)
        self._curv_scatter = sp.csr_matrix((np.ones(len(rows)), (rows, cols)),
                                           shape=(pr.size, 16 * H))
        self._P_curv: Array | None = None
        self._lam: dict[int, Array] = {}
        self._pending: dict[int, tuple[Array, Array, Array]] = {}
        self._active: dict[int, tuple[Index, Index]] = {}

    def _curvature_values(self, starts: Array, ubar: Array, lam: Array) -> Array:
        """Values of the eigen-clipped (positive semi-definite) dynamics curvature in ``P``."""
        # The Lagrangian term of the rows x_{k+1} - F(x_k, u_k) is -lam' F.
        blocks = -pose_step_curvature(starts, ubar, self.problem.intervals, lam)
        blocks[0, 0, :] = blocks[0, :, 0] = 0.0  # phi_0 is data, not a variable
        w, V = np.linalg.eigh(blocks)
        clipped = np.einsum("kij,kj,klj->kil", V, np.maximum(w, 0.0), V)
        return self._curv_scatter @ clipped.ravel()

    def _build_kkt_pattern(self, pr: Index, pc: Index) -> None:
        """Fixed sparsity of ``[[P, A'], [A, -diag(1 - active)]]`` for :meth:`_refine`."""
        n = self.problem.n_z
        A = self._A_pattern
        m = A.shape[0]
        ar = A.indices
        ac = np.repeat(np.arange(n), np.diff(A.indptr))
        self._A_rows = ar
        self._A_cols = ac
        self._P_rows, self._P_cols = pr, pc
        strict = pr != pc
        self._P_strict = np.flatnonzero(strict)
        rows = np.concatenate([pr, pc[strict], n + ar, ac, n + np.arange(m)])
        cols = np.concatenate([pc, pr[strict], ac, n + ar, n + np.arange(m)])
        ids = sp.coo_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)),
                            shape=(n + m, n + m)).tocsc()
        self._K_perm = ids.data.astype(np.int64) - 1
        self._K_indices = ids.indices.copy()
        self._K_indptr = ids.indptr.copy()
        self._K_shape = (n + m, n + m)

    def _setup(self, weights: dict[str, float]) -> osqp.OSQP:
        pb = self.problem
        qp = osqp.OSQP()
        P = self._P_pattern.copy()
        P.data = self._p_values(weights)
        A = self._A_pattern.copy()
        A.data = np.ones_like(A.data)
        m = A.shape[0]
        qp.setup(P, np.zeros(pb.n_z), A, -np.ones(m), np.ones(m), **self.settings)
        return qp

    def reset(self) -> None:
        """Forget warm starts: multiplier, curvature, and OSQP's own iterates (new workspaces)."""
        self.mu = self.problem.priority_weight
        self._lam = {}
        self._pending = {}
        self._active = {}
        self._P_curv = None
        self._qp = self._setup(self.problem.weighted())
        self._qp1 = self._setup(self._w1) if self.mode == "lexicographic" else None

    def _p_values(self, weights: dict[str, float]) -> Array:
        vals = _weighted_sum(self._P_vals, weights)
        return vals + self._P_curv if self._P_curv is not None else vals

    def _q(self, weights: dict[str, float], p: Array) -> Array:
        q = _weighted_sum({g: self._G[g] @ p for g in weights}, weights)
        if self._P_curv is not None:
            # The curvature term is 1/2 (z - zbar)' C (z - zbar) about the nominal zbar.
            q = q - self._sym_times(self._P_curv, self._z_nominal)
        return q

    def _sym_times(self, upper_values: Array, z: Array) -> Array:
        """``C z`` for the symmetric ``C`` of upper-triangle values on ``P``'s pattern."""
        pr, pc, n = self._P_rows, self._P_cols, self.problem.n_z
        out = np.bincount(pr, upper_values * z[pc], minlength=n).astype(float)
        strict = self._P_strict
        return out + np.bincount(pc[strict], upper_values[strict] * z[pr[strict]], minlength=n)

    # ------------------------------------------------------------------ solve
    def solve(self, request: SolveRequest) -> Plan:
        pb = self.problem
        t0 = time.perf_counter()
        H, h = pb.horizon, pb.intervals
        ubar = request.guess
        xbar = rollout(request.pose, ubar, h)
        starts = np.vstack([np.asarray(request.pose, dtype=float)[None, :], xbar[:-1]])
        A, B = pose_step_jacobians(starts, ubar, h)
        # d_k = xbar_{k+1} - A_k xbar_k - B_k ubar_k (the A_0 x_0 term moves to the left side
        # as data: x_0 = xbar_0 is fixed, so for k = 0 d_0 = xbar_1 - B_0 ubar_0).
        d = xbar - np.einsum("kij,kj->ki", B, ubar)
        d[1:] -= np.einsum("kij,kj->ki", A[1:], xbar[:-1])
        vals = np.concatenate([np.ones(3 * H), -A[1:].ravel(), -B.ravel(), self._c_vals])
        Ax = vals[self._A_perm]
        deq = d.ravel()
        lo = np.concatenate([deq, request.lo])
        hi = np.concatenate([deq, request.hi])
        x_ws = pb.join(xbar, ubar)
        self._starts, self._ubar, self._z_nominal = starts, ubar, x_ws
        p = request.p
        limit = request.time_limit
        if self.mode == "weighted":
            return self._solve_one(self._qp, pb.weighted(), p, Ax, lo, hi, x_ws, limit, t0)
        return self._solve_lexicographic(p, Ax, lo, hi, x_ws, limit, t0)

    def _remaining(self, limit: float | None, t0: float) -> float | None:
        if limit is None:
            return None
        return limit - (time.perf_counter() - t0)

    def _run(self, qp: osqp.OSQP, weights: dict[str, float], p: Array, limit: float | None,
             t0: float, new_P: bool) -> tuple[Any, str]:
        lam = self._lam.get(id(qp)) if self.curvature else None
        self._P_curv = None if lam is None else self._curvature_values(self._starts, self._ubar,
                                                                        lam)
        q = self._q(weights, p)
        Pv = self._p_values(weights)
        left = self._remaining(limit, t0)
        if left is not None and left <= 0:
            return None, "time budget exhausted"
        res: Any = self._shortcut(qp, Pv, q)
        if res is None:
            res = self._osqp(qp, q, Pv if new_P or self.curvature else None, limit, t0)
            if res is None:
                return None, "time budget exhausted"
            if res.info.status_val in _SOLVED and self.refine:
                self.refined += self._refine(res, Pv, q)
        if res.info.status_val in _SOLVED:
            lo, hi = self._bounds
            eq = lo == hi
            self._active[id(qp)] = ((res.y > _active_scale(res.y)) & ~eq,
                                    (res.y < -_active_scale(res.y)) & ~eq)
            if self.curvature:
                self._lam[id(qp)] = res.y[:self._n_eq].reshape(-1, 3).copy()
        return res, str(res.info.status)

    def _osqp(self, qp: osqp.OSQP, q: Array, Pv: Array | None, limit: float | None,
              t0: float) -> Any:
        """One OSQP solve on the current data; None if the time budget is exhausted."""
        data: dict[str, Array] = {"q": q}
        if Pv is not None:
            data["Px"] = Pv
        pending = self._pending.pop(id(qp), None)
        if pending is not None:  # one update, so OSQP factorises its KKT matrix once
            data["Ax"], data["l"], data["u"] = pending
        qp.update(**data)
        left = self._remaining(limit, t0)
        if left is not None:
            if left <= 0:
                return None
            qp.update_settings(time_limit=left)
        return qp.solve(raise_error=False)

    def _shortcut(self, qp: osqp.OSQP, Pv: Array, q: Array) -> _ActiveSetResult | None:
        """The exact optimum from a guessed active set, without OSQP, if a guess is right.

        The guess is the active set of ``qp``'s previous solution (no
        inequality active at the first solve), corrected up to
        :data:`SHORTCUT_CORRECTIONS` times where it is violated (saturation
        starting or ending); the KKT system is solved as in
        :meth:`_refine` (:meth:`_active_set_solution`). A feasible solution with
        multipliers of the right signs satisfies the KKT conditions of the
        convex QP (``P`` is positive semi-definite: the task Hessians plus
        the eigen-clipped curvature), so it is the optimum OSQP would
        approximate. OSQP is then skipped (no data update, no iterations):
        its pending constraint data stays queued for its next solve, and its
        warm start is set to this solution. Counted in :attr:`shortcuts`.
        """
        if not self.shortcut:
            return None
        guess = self._active.get(id(qp))
        if guess is None:  # first solve: the unsaturated active set
            none = np.zeros(self._bounds[0].size, dtype=bool)
            guess = (none, none)
        sol = self._active_set_solution(Pv, q, *guess, None, SHORTCUT_CORRECTIONS)
        if sol is None:
            return None
        z, lam = sol
        self.shortcuts += 1
        qp.warm_start(x=z, y=lam)
        return _ActiveSetResult(z, lam)

    def _active_set_solution(self, Pv: Array, q: Array, upper: Index, lower: Index,
                             scale: float | None, corrections: int = 0
                             ) -> tuple[Array, Array] | None:
        """``(z, lambda)`` solving the KKT system of an active set, if it is the optimum.

        Parameters
        ----------
        Pv, q : arrays
            Values of ``P`` on its pattern (upper triangle) and the linear cost.
        upper, lower : (m,) bool arrays
            Inequality rows active at their upper / lower bound (the equality
            rows are always active; inactive rows get ``lambda_i = 0``).
        scale : float, optional
            Tolerance of the multiplier signs; None scales it with the
            solution's own multipliers.
        corrections : int
            How many times a rejected active set may be corrected and solved
            again: violated inactive rows are added at the bound they cross,
            active rows with a multiplier of the wrong sign are dropped (a
            primal-dual active-set step). Only a solution passing the checks
            is returned, so this changes how often, never what, is accepted.

        Returns
        -------
        The primal-dual solution if it is feasible (to ``1e-9 (1 + |hi|)``)
        and its multipliers have the right signs, else None (also for a
        singular or non-finite system).
        """
        lo, hi = self._bounds
        eq = lo == hi
        n = self.problem.n_z
        tol = 1e-9 * (1.0 + np.abs(hi))
        for _ in range(corrections + 1):
            act = eq | upper | lower
            actf = act.astype(float)
            Av = self._Ax * actf[self._A_rows]
            vals = np.concatenate([Pv, Pv[self._P_strict], Av, Av, actf - 1.0])
            K = sp.csc_matrix((vals[self._K_perm], self._K_indices, self._K_indptr),
                              shape=self._K_shape)
            rhs = np.concatenate([-q, np.where(upper | eq, hi, lo) * actf])
            try:
                sol = spla.splu(K).solve(rhs)
            except RuntimeError:  # singular active set
                return None
            if not np.all(np.isfinite(sol)):
                return None
            z = sol[:n]
            lam = sol[n:]
            Az = np.bincount(self._A_rows, self._Ax * z[self._A_cols], minlength=lo.size)
            above = ~act & (Az > hi + tol)
            below = ~act & (Az < lo - tol)
            s = _active_scale(lam) if scale is None else scale
            drop_upper = upper & (lam < -s)
            drop_lower = lower & (lam > s)
            if not (above.any() or below.any() or drop_upper.any() or drop_lower.any()):
                return z, lam
            upper = (upper & ~drop_upper) | above
            lower = (lower & ~drop_lower) | below
        return None

    def _refine(self, res: Any, Pv: Array, q: Array) -> int:
        """Replace OSQP's solution by the exact solution of its active set, if that is valid.

        OSQP's termination test is relative to the largest terms of the KKT
        conditions; with task weights of 1000 : 1 that leaves errors in the
        low-priority directions which the closed loop integrates (measured:
        0.15 m of position drift in 2 s under heading priority on a feasible
        lemniscate, with OSQP reporting "solved" and a successful polish).
        The KKT system of the rows OSQP reports active (equalities, and
        inequalities with a non-zero dual) is solved by a sparse LU on a
        fixed sparsity pattern (:meth:`_active_set_solution`); the result is
        kept if it is feasible and its multipliers have the right signs,
        i.e. if it is the exact optimum.

        Returns 1 if the solution was replaced, else 0.
        """
        lo, hi = self._bounds
        y = res.y
        scale = _active_scale(y)
        eq = lo == hi
        # OSQP's active set can be off by a few rows; the same corrections as the shortcut's.
        sol = self._active_set_solution(Pv, q, (y > scale) & ~eq, (y < -scale) & ~eq, scale,
                                        SHORTCUT_CORRECTIONS)
        if sol is None:
            return 0
        res.x, res.y = sol  # exact multipliers too (the curvature term uses them)
        return 1

    def _load(self, qp: osqp.OSQP, Ax: Array, lo: Array, hi: Array) -> None:
        """Queue the constraint data for ``qp``'s next solve (and keep it for the refinement)."""
        self._pending[id(qp)] = (Ax, lo, hi)
        self._Ax = Ax
        self._bounds = (lo, hi)

    def _solve_one(self, qp: osqp.OSQP, weights: dict[str, float], p: Array, Ax: Array,
                   lo: Array, hi: Array, x_ws: Array, limit: float | None, t0: float) -> Plan:
        self._load(qp, Ax, lo, hi)
        # Primal warm start from the nominal; OSQP keeps the previous duals itself.
        qp.warm_start(x=x_ws)
        res, status = self._run(qp, weights, p, limit, t0, False)
        return self._plan(res, status, p, res.info.iter if res is not None else 0, 1)

    def _plan(self, res: Any, status: str, p: Array, iters: int, solves: int,
              bound: float = math.nan) -> Plan:
        pb = self.problem
        H = pb.horizon
        if res is None or res.info.status_val not in _SOLVED:
            nan = np.full((H, 3), np.nan)
            return Plan(False, status, nan, nan, {}, iters, solves, bound)
        z = res.x.copy()
        poses, twists = pb.split(z)
        return Plan(True, status, twists, poses, pb.costs(z, p), iters, solves, bound)

    def _solve_lexicographic(self, p: Array, Ax: Array, lo: Array, hi: Array, x_ws: Array,
                             limit: float | None, t0: float) -> Plan:
        pb = self.problem
        hi_g, lo_g = pb.high, pb.low
        qp1 = self._qp1
        assert qp1 is not None
        self._load(qp1, Ax, lo, hi)
        qp1.warm_start(x=x_ws)
        res1, status1 = self._run(qp1, self._w1, p, limit, t0, False)
        if res1 is None or res1.info.status_val not in _SOLVED:
            return self._plan(None, f"stage 1: {status1}", p, 0, 1)
        iters = [int(res1.info.iter)]
        z1 = res1.x.copy()
        j_star = self._cost(hi_g, z1, p)
        bound = (1.0 + self.tol) * j_star + LEXICOGRAPHIC_ATOL
        qp = self._qp
        self._load(qp, Ax, lo, hi)
        qp.warm_start(x=z1)

        def scalarised(mu: float) -> tuple[Any, float] | None:
            res, _ = self._run(qp, {hi_g: mu, lo_g: 1.0, "rate": 1.0}, p, limit, t0, True)
            if res is None or res.info.status_val not in _SOLVED:
                return None
            iters.append(int(res.info.iter))
            return res, self._cost(hi_g, res.x, p)

        out = search_multiplier(scalarised, j_star, bound, self.mu)
        self.mu = out.mu
        if out.result is None:
            # No scalarised solve met the bound: stage 1's solution does.
            return self._plan(res1, "solved (stage 1)", p, sum(iters), 1 + out.evaluations, bound)
        return self._plan(out.result, "solved", p, sum(iters), 1 + out.evaluations, bound)

    def _cost(self, group: str, z: Array, p: Array) -> float:
        r = self.problem.residual(group, z, p)
        return float(r @ r)


class _ActiveSetInfo:
    """The ``info`` of an :class:`_ActiveSetResult`: solved, no OSQP iterations."""

    status = "solved"
    status_val = osqp.SolverStatus.OSQP_SOLVED
    iter = 0


class _ActiveSetResult:
    """A QP solution from a guessed active set, shaped like OSQP's (``x``, ``y``, ``info``)."""

    info = _ActiveSetInfo()

    def __init__(self, x: Array, y: Array) -> None:
        self.x = x
        self.y = y


def _active_scale(y: Array) -> float:
    """Multipliers beyond this magnitude mark a row active (relative to the largest)."""
    return 1e-9 * (1.0 + float(np.max(np.abs(y))))


def _weighted_sum(parts: dict[str, Any], weights: dict[str, float]) -> Array:
    out: Array | None = None
    for g, w in weights.items():
        term = w * parts[g]
        out = term if out is None else out + term
    assert out is not None
    return out

