"""The comparison of ``qpguide bench mpc``: a plain warm-started OSQP loop of the same LTV MPC.

:class:`PlainOSQPMPC` is what a competent user writes for the problem of
:class:`~qpguide.guidance.mpc.problem.MPCProblem` (weighted mode): OSQP set up once on
fixed sparsity, each step only updating the values (vectorised, the changing entries'
indices precomputed) and solving warm-started (eps 1e-6). :class:`ExactQP` solves the
very QP exactly, to measure what eps 1e-6 costs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.mpc.discretisation import (
    pose_step_curvature,
    pose_step_jacobians,
    rollout,
    twist_between,
)
from qpguide.guidance.mpc.problem import MPCProblem
from qpguide.limits import project_to_bound, solver_bounds
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.tasks import wrap_angles

__all__ = ["PlainOSQPMPC", "PLAIN_SETTINGS", "ExactQP"]

Array = NDArray[np.float64]

PLAIN_SETTINGS: dict[str, Any] = {"eps_abs": 1e-6, "eps_rel": 1e-6, "warm_starting": True,
                                  "verbose": False}
"""OSQP settings of the plain loop: eps 1e-6, warm start, OSQP's defaults otherwise."""


class PlainOSQPMPC(GuidanceLaw):
    """The LTV MPC (weighted mode) as a plain warm-started OSQP loop (module docstring):
    the options of :class:`~qpguide.guidance.mpc.MPCGuidance`, and OSQP ``settings``
    overriding :data:`PLAIN_SETTINGS`."""

    name = "mpc_plain_osqp"

    def __init__(self, robot: Robot, priority: str = "position", kr: float = 2.0,
                 kphi: float = 2.0, horizon: int = 20, step: float = 0.1, period: float = 0.01,
                 priority_weight: float = 1000.0, rate_weight: float = 1e-3,
                 settings: dict[str, Any] | None = None) -> None:
        super().__init__(robot, priority, kr, kphi)
        pb = MPCProblem(robot, horizon, step, period, self.position_task, self.heading_task,
                        priority, priority_weight, rate_weight)
        self.problem = pb
        self.settings = {**PLAIN_SETTINGS, **(settings or {})}
        H, n = horizon, pb.n_z
        w = pb.weighted()
        # Cost: 1/2 z'Pz + q'z with P = 2 sum w_g S_g'S_g (upper triangle), q = G p.
        P0 = sp.csc_matrix((n, n))
        G = sp.csc_matrix((n, pb.n_p))
        for g, wg in w.items():
            P0 = P0 + 2.0 * wg * (pb.S[g].T @ pb.S[g])
            G = G + 2.0 * wg * (pb.S[g].T @ pb.U[g])
        self.G = sp.csr_matrix(G)
        # P's pattern: the cost plus the curvature blocks on (phi_k, u_k), k >= 1 for phi.
        blocks = []
        for k in range(H):
            iu = pb.u_index(k)
            blocks.append([pb.x_index(k) + 2 if k else -1, iu, iu + 1, iu + 2])
        self.curv_idx = np.array(blocks)  # (H, 4), -1: phi_0 (data)
        bi = np.repeat(self.curv_idx, 4, axis=1).reshape(H, 4, 4)
        bj = np.tile(self.curv_idx, 4).reshape(H, 4, 4)
        keep = (bi >= 0) & (bj >= 0) & (bi <= bj)
        mark = sp.csc_matrix((np.ones(int(keep.sum())), (bi[keep], bj[keep])), shape=(n, n))
        P = sp.csc_matrix(sp.triu(abs(P0) + mark) > 0, dtype=float)  # the union pattern
        P.sort_indices()
        pr = P.indices
        pc = np.repeat(np.arange(n), np.diff(P.indptr))
        P.data = np.asarray(sp.csr_matrix(P0)[pr, pc], dtype=float).ravel()
        self.P = P
        self.P_base = P.data.copy()
        self.curv_keep = keep
        self.curv_slot = _positions(P, bi[keep], bj[keep])
        # Constraints: [dynamics; C] z, the Jacobian blocks' slots in A.data precomputed.
        rows, cols, vals = [], [], []
        for k in range(H):
            for i in range(3):
                rows.append(3 * k + i)
                cols.append(pb.x_index(k + 1) + i)
                vals.append(1.0)
                for j in range(3):
                    if k > 0:
                        rows.append(3 * k + i)
                        cols.append(pb.x_index(k) + j)
                        vals.append(1.0)
                    rows.append(3 * k + i)
                    cols.append(pb.u_index(k) + j)
                    vals.append(1.0)
        E = sp.csc_matrix((vals, (rows, cols)), shape=(3 * H, n))
        A = sp.vstack([E, pb.C], format="csc")
        A.sort_indices()
        self.A = A
        k_a, i_a, j_a = np.meshgrid(np.arange(1, H), np.arange(3), np.arange(3), indexing="ij")
        self.slot_A = _positions(A, (3 * k_a + i_a).ravel(),
                                 (3 * (k_a - 1) + j_a).ravel())  # x_k = z[3(k-1):]
        k_b, i_b, j_b = np.meshgrid(np.arange(H), np.arange(3), np.arange(3), indexing="ij")
        self.slot_B = _positions(A, (3 * k_b + i_b).ravel(), (3 * H + 3 * k_b + j_b).ravel())
        lo_c, hi_c = solver_bounds(*pb.bounds(np.zeros(robot.n_wheels), period))
        self.lo_c, self.hi_c = lo_c, hi_c
        self.n_eq = 3 * H
        self.last_result: Any = None
        """OSQP's result of the last solve."""
        self.last_qp: tuple[Array, Array, Array, Array, Array] | None = None
        """``(P.data, q, A.data, l, u)`` of the last QP, on the patterns of :attr:`P`, :attr:`A`."""
        self._setup()
        self.failures = 0
        """Steps whose OSQP solve did not report "solved" (the previous plan was used)."""

    def _setup(self) -> None:
        self.osqp = osqp.OSQP()
        lo = np.concatenate([np.zeros(self.n_eq), self.lo_c])
        hi = np.concatenate([np.zeros(self.n_eq), self.hi_c])
        self.osqp.setup(self.P, np.zeros(self.problem.n_z), self.A, lo, hi, **self.settings)
        self.plan: Array | None = None
        self.t_plan = 0.0
        self.lam: Array | None = None
        self._qdot_prev = np.zeros(self.robot.n_wheels)

    def reset(self) -> None:
        super().reset()
        self._setup()

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> Array:
        pb = self.problem
        x0 = (float(pose[0]), float(pose[1]), float(pose[2]))
        # Reference preview on the grid, one call per grid time.
        samples = [reference(t + o) for o in pb.offsets.tolist()]
        r = np.array([s.r for s in samples])
        phid = np.array([s.phi for s in samples])
        phi = np.empty_like(phid)
        phi[0] = x0[2] + wrap_angles(phid[0] - x0[2])
        phi[1:] = phi[0] + np.cumsum(wrap_angles(np.diff(phid)))
        ff = twist_between(np.column_stack([r, phi]), pb.intervals)
        u_prev = self.robot.J_pinv @ self._qdot_prev
        p = np.concatenate([x0, r.ravel(), phi, u_prev])
        # Nominal: the previous plan at the new grid times, the feed-forward plan after it.
        ubar = ff
        if self.plan is not None:
            off = pb.offsets
            j = np.searchsorted(off, t - self.t_plan + off[:-1] + 1e-9, side="right") - 1
            inside = j < pb.horizon
            ubar = ff.copy()
            ubar[inside] = self.plan[j[inside]]
        h = pb.intervals
        xbar = rollout(x0, ubar, h)
        starts = np.vstack([np.array(x0)[None, :], xbar[:-1]])
        Ak, Bk = pose_step_jacobians(starts, ubar, h)
        d = xbar - np.einsum("kij,kj->ki", Bk, ubar)
        d[1:] -= np.einsum("kij,kj->ki", Ak[1:], xbar[:-1])
        self.A.data[self.slot_A] = -Ak[1:].ravel()
        self.A.data[self.slot_B] = -Bk.ravel()
        zbar = np.concatenate([xbar.ravel(), ubar.ravel()])
        Pdata = self.P_base.copy()
        q = self.G @ p
        if self.lam is not None:  # the convexified curvature about the nominal
            C = -pose_step_curvature(starts, ubar, h, self.lam)
            C[0, 0, :] = C[0, :, 0] = 0.0
            ev, V = np.linalg.eigh(C)
            C = np.einsum("kij,kj,klj->kil", V, np.maximum(ev, 0.0), V)
            Pdata[self.curv_slot] += C[self.curv_keep]
            Cz = np.einsum("kij,kj->ki", C, np.where(self.curv_idx >= 0,
                                                      zbar[self.curv_idx], 0.0))
            q -= np.bincount(self.curv_idx[:, 1:].ravel(), Cz[:, 1:].ravel(),
                             minlength=pb.n_z)
            q -= np.bincount(self.curv_idx[1:, 0], Cz[1:, 0], minlength=pb.n_z)
        deq = d.ravel()
        lo, hi = np.concatenate([deq, self.lo_c]), np.concatenate([deq, self.hi_c])
        self.osqp.update(q=q, Px=Pdata, Ax=self.A.data, l=lo, u=hi)
        self.last_qp = (Pdata, q, self.A.data.copy(), lo, hi)
        self.osqp.warm_start(x=zbar)
        res = self.osqp.solve(raise_error=False)
        if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
            twists = res.x[3 * pb.horizon:].reshape(-1, 3)
            self.plan, self.t_plan = twists, t
            self.lam = res.y[:self.n_eq].reshape(-1, 3).copy()
            u0 = twists[0]
        else:
            self.failures += 1
            self.fallbacks += 1
            u0 = self._shifted(t)
        qdot = project_to_bound(self.robot.J @ u0, self.robot.qdot_max)
        self._qdot_prev = qdot
        self.saturated = bool(np.max(np.abs(qdot) / self.robot.qdot_max) >= 1.0 - 1e-4)
        self.last_result = res
        return qdot

    def _shifted(self, t: float) -> Array:
        if self.plan is None:
            return np.zeros(3)
        off = self.problem.offsets
        j = int(np.searchsorted(off, t - self.t_plan + 1e-9, side="right")) - 1
        return self.plan[min(max(j, 0), self.problem.horizon - 1)]


def _positions(M: sp.csc_matrix, rows: NDArray[Any], cols: NDArray[Any]) -> NDArray[np.int64]:
    """Index in ``M.data`` of each entry ``(rows[i], cols[i])`` (all stored in ``M``)."""
    out = np.empty(len(rows), dtype=np.int64)
    for i, (a, b) in enumerate(zip(np.asarray(rows).tolist(), np.asarray(cols).tolist(),
                                   strict=True)):
        lo, hi = M.indptr[b], M.indptr[b + 1]
        hit = np.flatnonzero(M.indices[lo:hi] == a)
        if hit.size != 1:
            raise ValueError(f"entry ({a}, {b}) is not stored")
        out[i] = lo + int(hit[0])
    return out


class ExactQP:
    """The exact solution of a plain loop's last QP by the LTV MPC's active-set solver,
    from OSQP's active set (then the previous exact one), checked by its KKT tests."""

    def __init__(self, plain: PlainOSQPMPC) -> None:
        from qpguide.guidance.mpc.ltv.patterns import QPPatterns

        self.plain = plain
        self.patterns = QPPatterns(plain.problem)
        pat = self.patterns
        self.map_P = _positions(plain.P, pat.P_rows, pat.P_cols)
        self.map_A = _positions(plain.A, pat.A_rows, pat.A_cols)
        self.equality = np.arange(plain.A.shape[0]) < plain.n_eq
        self.active: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None
        self.failures = 0

    def first_twist(self) -> Array | None:
        """``u_0`` of the exact optimum of the plain loop's last QP (None: not found)."""
        from qpguide.guidance.mpc.ltv.active_set import active_scale, active_set_solution

        assert self.plain.last_qp is not None
        Pd, q, Ad, lo, hi = self.plain.last_qp
        Pv, Ax = Pd[self.map_P], Ad[self.map_A]
        y = self.plain.last_result.y
        eq = self.equality
        scale = active_scale(y)
        guesses = [((y > scale) & ~eq, (y < -scale) & ~eq)]
        if self.active is not None:
            guesses.append(self.active)
        for upper, lower in guesses:
            sol = active_set_solution(self.patterns, Pv, q, Ax, lo, hi, upper, lower, None, 10,
                                      equality=eq)
            if sol is not None:
                z, lam = sol
                s = active_scale(lam)
                self.active = ((lam > s) & ~eq, (lam < -s) & ~eq)
                n = self.plain.problem.n_z
                out: Array = z[n // 2:n // 2 + 3]
                return out
        self.failures += 1
        return None
