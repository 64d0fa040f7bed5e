"""The nonlinear MPC: a CasADi multiple-shooting NLP, solved by SQP with OSQP or by IPOPT.

The cost and limits are :mod:`.problem`'s, the exact step an equality
(:func:`~.discretisation.pose_step_casadi`); solvers are built once and
warm-started by the previous primal and dual solution. CasADi's exact
Hessian is indefinite here (OSQP rejects its QPs), so ``sqpmethod`` gets a
Gauss-Newton Hessian ``2 sum_g w_g S_g' S_g`` (exact for the cost), OSQP at
``eps = 1e-6`` with polishing, and a real-time iteration: at most 5 SQP
iterations per step, the last iterate's twists kept when they meet the wheel
limits (:data:`PRIMAL_TOL`; the plan rolled out), the next step warm-started
from it (median cost gap to IPOPT about 1e-6). ``solver_options=
{"hessian_approximation": "exact"}`` gives CasADi's behaviour, ``{"max_iter":
50}`` converged solves. Lexicographic stage 2: the scalarised NLP ``J_low +
J_rate + mu J_high``, ``mu`` a parameter (:mod:`.lexicographic`).
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from qpguide.errors import OptionError
from qpguide.guidance.mpc.discretisation import pose_step_casadi, rollout
from qpguide.guidance.mpc.lexicographic import search_multiplier
from qpguide.guidance.mpc.plan import Plan, SolveRequest
from qpguide.guidance.mpc.problem import (
    GROUPS,
    LEXICOGRAPHIC_ATOL,
    STAGE1_REGULARISATION,
    MPCProblem,
)

__all__ = ["NonlinearSolver", "SQP_OPTIONS", "IPOPT_OPTIONS", "QP_OSQP_OPTIONS"]

Array = NDArray[np.float64]

QP_OSQP_OPTIONS: dict[str, Any] = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "polish": True,
    "check_termination": 5,
    "max_iter": 4000,
    "verbose": False,
}
"""OSQP settings of the SQP's QP subproblems."""

SQP_OPTIONS: dict[str, Any] = {
    "max_iter": 5,
    "tol_pr": 1e-9,
    "tol_du": 1e-9,
    "min_step_size": 1e-12,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
    "print_time": False,
    "error_on_fail": False,
}
"""``sqpmethod`` options (``qpsol`` is OSQP with :data:`QP_OSQP_OPTIONS`)."""

IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-8,
    "ipopt.max_iter": 200,
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.mu_init": 1e-4,
    "print_time": False,
    "error_on_fail": False,
}
"""IPOPT options (warm-started, interior point started close to the boundary)."""

PRIMAL_TOL = 1e-6
"""Largest wheel-limit violation of a kept SQP iterate [rad/s] (the command is projected anyway)."""

HESSIANS = ("convexified", "gauss-newton", "exact", "limited-memory")
"""Hessians of ``sqpmethod``: the first two are built here and passed as ``hess_lag``."""


class NonlinearSolver:
    """CasADi backend of the MPC (module docstring).

    ``options``: ``nlpsol`` options overriding the defaults; for
    ``"sqpmethod"``, ``{"hessian_approximation": ...}`` (one of :data:`HESSIANS`)
    and ``{"qpsol_options": {"osqp": {...}}}`` replace the Hessian and the OSQP
    settings. ``codegen``: C code of the NLP functions (:mod:`.codegen`).
    """

    def __init__(self, problem: MPCProblem, mode: str = "weighted",
                 lexicographic_tol: float = 1e-3, solver: str = "sqpmethod",
                 options: dict[str, Any] | None = None, codegen: bool = False) -> None:
        self.problem = problem
        self.mode = mode
        self.tol = lexicographic_tol
        self.solver_name = solver
        self.codegen = codegen
        pb = problem
        H = pb.horizon
        z = ca.SX.sym("z", pb.n_z)
        p = ca.SX.sym("p", pb.n_p)
        # Dynamics: x_{k+1} - F(x_k, u_k, h_k) = 0 (multiple shooting), x_0 = p[0:3].
        xk = ca.SX.sym("x", 3)
        uk = ca.SX.sym("u", 3)
        hk = ca.SX.sym("h")
        F = ca.Function("F", [xk, uk, hk], [pose_step_casadi(xk, uk, hk)])
        self._F = F
        self._h_row = ca.DM(pb.intervals).T
        X = ca.reshape(z[:3 * H], 3, H)
        U = ca.reshape(z[3 * H:], 3, H)
        starts = ca.horzcat(p[0:3], X[:, :H - 1]) if H > 1 else p[0:3]
        self._starts_twists = (starts, U)
        Fmap = F.map(H)
        g_dyn = ca.vec(X - Fmap(starts, U, self._h_row))
        g_lin = ca.mtimes(_dm(pb.C), z)
        J = {}
        for g in GROUPS:
            r = ca.mtimes(_dm(pb.S[g]), z) + ca.mtimes(_dm(pb.U[g]), p)
            J[g] = ca.sumsqr(r)
        self._J = ca.Function("J", [z, p], [J[g] for g in GROUPS])
        self._n_dyn = 3 * H
        self._n_lin = pb.n_constraints
        opts = dict(options or {})
        hess = opts.pop("hessian_approximation", "gauss-newton")
        if hess not in HESSIANS:
            raise OptionError(f"solver_options: hessian_approximation must be one of "
                             f"{', '.join(HESSIANS)}, got {hess!r}")
        self.hessian = hess
        self._opts = opts
        hi, lo = pb.high, pb.low
        eps = STAGE1_REGULARISATION
        self._solvers: dict[str, Any] = {}
        if mode == "weighted":
            # Scaled so the high-priority weight is 1: the SQP's tolerances are absolute.
            w = {g: v / pb.priority_weight for g, v in pb.weighted().items()}
            f = sum((w[g] * J[g] for g in GROUPS), ca.SX(0))
            self._solvers["main"] = self._nlpsol("mpc", z, p, f, ca.vertcat(g_dyn, g_lin), w)
        else:
            w1 = {hi: 1.0, lo: eps, "rate": eps}
            f1 = sum((w1[g] * J[g] for g in GROUPS), ca.SX(0))
            self._solvers["stage1"] = self._nlpsol("mpc_stage1", z, p, f1,
                                                   ca.vertcat(g_dyn, g_lin), w1)
            mu = ca.SX.sym("mu")
            w2 = {hi: mu, lo: 1.0, "rate": 1.0}
            f2 = mu * J[hi] + J[lo] + J["rate"]
            self._solvers["stage2"] = self._nlpsol("mpc_stage2", z, ca.vertcat(p, mu), f2,
                                                   ca.vertcat(g_dyn, g_lin), w2)
        self.mu = problem.priority_weight
        """Lexicographic mode: the multiplier of the last stage 2 (the next one starts there)."""
        self._warm: dict[str, tuple[Array, Array] | None] = {k: None for k in self._solvers}

    def _nlpsol(self, name: str, z: Any, p: Any, f: Any, g: Any, weights: dict[str, Any]
                ) -> Any:
        """One ``nlpsol`` of the cost ``sum_g weights[g] J_g`` (weights may be parameters)."""
        nlp = {"x": z, "p": p, "f": f, "g": g}
        if self.solver_name == "ipopt":
            opts = {**IPOPT_OPTIONS, **self._opts}
            if self.hessian == "limited-memory":
                opts["ipopt.hessian_approximation"] = "limited-memory"
            return self._create(name, "ipopt", nlp, opts)
        opts = {**SQP_OPTIONS, "qpsol": "osqp",
                "qpsol_options": {"osqp": dict(QP_OSQP_OPTIONS), "warm_start_primal": True,
                                  "warm_start_dual": True, "error_on_fail": False,
                                  "print_time": False}}
        user = dict(self._opts)
        if "qpsol_options" in user:
            opts["qpsol_options"] = {**opts["qpsol_options"], **user.pop("qpsol_options")}
        opts.update(user)
        if self.hessian == "limited-memory":
            opts["hessian_approximation"] = "limited-memory"
        elif self.hessian in ("gauss-newton", "convexified"):
            opts["hess_lag"] = self._gauss_newton(z, p, g, weights,
                                                  self.hessian == "convexified")
        return self._create(name, "sqpmethod", nlp, opts)

    def _create(self, name: str, plugin: str, nlp: dict[str, Any], opts: dict[str, Any]) -> Any:
        if self.codegen:
            from qpguide.guidance.mpc.codegen import compiled_nlpsol

            return compiled_nlpsol(name, plugin, nlp, opts)
        return ca.nlpsol(name, plugin, nlp, opts)

    def _gauss_newton(self, z: Any, p: Any, g: Any, weights: dict[str, Any],
                      convexified: bool) -> Any:
        """``hess_lag``: ``lam_f 2 sum_g w_g S_g'S_g``; ``convexified`` adds each step's
        ``-lam_k' d2F(x_k, u_k)`` on ``(phi_k, u_k)``, shifted by its Gershgorin bound."""
        pb = self.problem
        H = pb.horizon
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", g.numel())
        Hf = ca.SX(pb.n_z, pb.n_z)
        for grp, w in weights.items():
            Hf = Hf + w * ca.sparsify(ca.DM(pb.hessian({grp: 1.0})))
        Hl = lam_f * Hf
        if convexified:
            xs = ca.SX.sym("x", 3)
            us = ca.SX.sym("u", 3)
            ls = ca.SX.sym("l", 3)
            hs = ca.SX.sym("h")
            v = ca.vertcat(xs[2], us)
            B = ca.hessian(-ca.dot(ls, self._F(xs, us, hs)), v)[0]
            B = ca.densify(B)
            off = ca.sum2(ca.fabs(B)) - ca.fabs(ca.diag(B))
            shift = ca.mmax(ca.fmax(off - ca.diag(B), 0))
            Bc = ca.Function("Bc", [xs, us, ls, hs], [B + shift * ca.SX.eye(4)])
            starts, U = self._starts_twists
            lam_dyn = ca.reshape(lam_g[:3 * H], 3, H)
            blocks = Bc.map(H)(starts, U, lam_dyn, self._h_row)
            Hd = ca.SX(pb.n_z, pb.n_z)
            for k in range(H):
                Bk = blocks[:, 4 * k:4 * (k + 1)]
                iu = pb.u_index(k)
                Hd[iu:iu + 3, iu:iu + 3] += Bk[1:, 1:]
                if k > 0:
                    ip = pb.x_index(k) + 2
                    Hd[ip, ip] += Bk[0, 0]
                    Hd[ip, iu:iu + 3] += Bk[0, 1:]
                    Hd[iu:iu + 3, ip] += Bk[1:, 0]
            Hl = Hl + Hd
        # sqpmethod wants the full symmetric matrix (it asserts a symmetric sparsity).
        return ca.Function("hess_lag", [z, p, lam_f, lam_g], [ca.SX(Hl)],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    def solver_stats(self, stage: str = "main") -> dict[str, Any]:
        """CasADi's statistics of the last solve of ``"main"``, ``"stage1"`` or ``"stage2"``."""
        stats: dict[str, Any] = self._solvers[stage].stats()
        return stats

    def reset(self) -> None:
        self._warm = {k: None for k in self._solvers}
        self.mu = self.problem.priority_weight

    def _call(self, key: str, z0: Array, p: Array, lbg: Array, ubg: Array,
              pose: tuple[float, float, float] | None = None) -> tuple[bool, str, Array, int]:
        solver = self._solvers[key]
        args: dict[str, Any] = {"x0": z0, "p": p, "lbg": lbg, "ubg": ubg}
        warm = self._warm[key]
        if warm is not None:
            args["lam_x0"], args["lam_g0"] = warm
        try:
            sol = solver(**args)
        except RuntimeError as exc:  # e.g. OSQP refusing a non-convex QP (exact Hessian)
            self._warm[key] = None
            return False, f"solver error: {str(exc).splitlines()[-1]}", np.full_like(z0, np.nan), 0
        st = solver.stats()
        ok = bool(st.get("success", False))
        status = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", 0))
        zs = np.asarray(sol["x"], dtype=float).ravel()
        if not ok and self.solver_name == "sqpmethod" and status == "Maximum_Iterations_Exceeded":
            # Real-time iteration (module docstring): keep the last iterate's twists if they meet
            # the (linear) wheel limits, and make the plan dynamically exact by rolling them out.
            gv = np.asarray(sol["g"], dtype=float).ravel()[self._n_dyn:self._n_dyn + self._n_lin]
            lo = lbg[self._n_dyn:self._n_dyn + self._n_lin]
            hi = ubg[self._n_dyn:self._n_dyn + self._n_lin]
            viol = float(np.max(np.maximum(lo - gv, 0.0) + np.maximum(gv - hi, 0.0), initial=0.0))
            if viol <= PRIMAL_TOL and pose is not None:
                poses, twists = self.problem.split(zs)
                zs = self.problem.join(rollout(pose, twists, self.problem.intervals), twists)
                ok, status = True, f"{status} (last iterate, rolled out)"
        if ok and np.all(np.isfinite(zs)):
            self._warm[key] = (np.asarray(sol["lam_x"], dtype=float).ravel(),
                               np.asarray(sol["lam_g"], dtype=float).ravel())
        else:
            ok = False
            self._warm[key] = None
        return ok, status, zs, iters

    def solve(self, request: SolveRequest) -> Plan:
        pb = self.problem
        t0 = time.perf_counter()
        H = pb.horizon
        xbar = rollout(request.pose, request.guess, pb.intervals)
        z0 = pb.join(xbar, request.guess)
        zeros = np.zeros(self._n_dyn)
        lbg = np.concatenate([zeros, request.lo])
        ubg = np.concatenate([zeros, request.hi])
        p = request.p
        nan = np.full((H, 3), np.nan)
        if self.mode == "weighted":
            ok, status, z, iters = self._call("main", z0, p, lbg, ubg, request.pose)
            if not ok:
                return Plan(False, status, nan, nan, {}, iters, 1)
            return self._plan(z, p, status, iters, 1)
        ok, status, z1, it1 = self._call("stage1", z0, p, lbg, ubg, request.pose)
        if not ok:
            return Plan(False, f"stage 1: {status}", nan, nan, {}, it1, 1)
        j_star = self._costs(z1, p)[pb.high]
        bound = (1.0 + self.tol) * j_star + LEXICOGRAPHIC_ATOL
        counts = [it1]
        start = [z1]
        limit = request.time_limit

        def scalarised(mu: float) -> tuple[Array, float] | None:
            if limit is not None and time.perf_counter() - t0 > limit:
                return None
            ok, _, z, it = self._call("stage2", start[0], np.append(p, mu), lbg, ubg,
                                        request.pose)
            counts.append(it)
            if not ok:
                return None
            start[0] = z
            return z, self._costs(z, p)[pb.high]

        out = search_multiplier(scalarised, j_star, bound, self.mu)
        self.mu = out.mu
        if out.result is None:
            if out.failed:
                return Plan(False, "stage 2: solver failed or time budget exhausted", nan, nan,
                            {}, sum(counts), 1 + out.evaluations, bound)
            return self._plan(z1, p, "solved (stage 1)", sum(counts), 1 + out.evaluations, bound)
        return self._plan(out.result, p, "solved", sum(counts), 1 + out.evaluations, bound)

    def _costs(self, z: Array, p: Array) -> dict[str, float]:
        vals = self._J(z, p)
        return {g: float(v) for g, v in zip(GROUPS, vals, strict=True)}

    def _plan(self, z: Array, p: Array, status: str, iters: int, solves: int,
              bound: float = float("nan")) -> Plan:
        poses, twists = self.problem.split(z)
        return Plan(True, status, twists.copy(), poses.copy(), self._costs(z, p), iters, solves,
                    bound)


def _dm(M: Any) -> Any:
    """A scipy sparse matrix as a sparse CasADi ``DM`` (structural zeros dropped)."""
    return ca.sparsify(ca.DM(M.toarray()))
