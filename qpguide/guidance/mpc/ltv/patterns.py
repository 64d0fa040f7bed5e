"""Fixed sparsity of the LTV MPC's QP: the constraint matrix, the cost and the KKT system.

The QP of every step has the same sparsity (:mod:`.solver`); only values
change. :class:`QPPatterns` computes the patterns once per problem, with
permutations that scatter the values of a step into them, so that a step
never builds a sparse matrix from coordinates:

- ``A = [E; C]``: the linearised dynamics ``x_{k+1} - A_k x_k - B_k u_k``
  (identity, ``-A_k`` and ``-B_k`` blocks) over the limit rows ``C`` of
  :class:`~qpguide.guidance.mpc.problem.MPCProblem`;
- ``P``: the union of the task Hessians, the rate Hessian and the 4x4
  blocks of the dynamics' curvature on ``(phi_k, u_k)`` (upper triangle);
- the KKT matrix ``[[P, A'], [A, -diag(1 - active)]]`` of an active set
  (:mod:`.active_set`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide.guidance.mpc.problem import MPCProblem

__all__ = ["QPPatterns", "COST_GROUPS"]

Array = NDArray[np.float64]
Index = NDArray[Any]

COST_GROUPS = ("position", "heading", "rate")
"""Cost groups whose Hessians and gradient maps are precomputed."""


class QPPatterns:
    """Sparsity patterns and scatter permutations of one MPC problem (module docstring).

    Parameters
    ----------
    problem : MPCProblem

    Attributes
    ----------
    n_eq : int
        Equality rows (``3 H``, the dynamics).
    A_pattern : (3H + m, 6H) csc_matrix
        Pattern of ``A`` (values are placeholders).
    A_perm : (nnz,) int array
        ``A.data = vals[A_perm]`` for ``vals`` in the order of :meth:`A_values`.
    A_rows, A_cols : int arrays
        Row and column of every stored entry of ``A``.
    P_pattern : csc_matrix
        Pattern of ``P`` (upper triangle).
    P_rows, P_cols : int arrays
        Row and column of every stored entry of ``P``.
    P_strict : int array
        Entries of ``P`` above the diagonal.
    P_group_values : dict
        Values of each group's Hessian on ``P``'s pattern.
    gradient_maps : dict
        ``q = G p`` of each group at ``z = 0``.
    curvature_scatter : csr_matrix
        Maps the ``16 H`` entries of the curvature blocks to ``P``'s values.
    """

    def __init__(self, problem: MPCProblem) -> None:
        pb = problem
        H = pb.horizon
        self.problem = pb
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
        self.n_eq = 3 * H
        self.constraint_values = Cc.data.astype(float)
        # Entries of the decoupled rows (their values change every step): where they sit in
        # constraint_values, and which entry of DecoupledRows.coefficients (m, 3) they take.
        dec = Cc.row >= pb.decoupled_offset
        self.decoupled_entries = np.flatnonzero(dec)
        m = pb.decoupled_rows_per_stage
        stage = (Cc.row[dec] - pb.decoupled_offset) // max(m, 1)
        self.decoupled_take = (3 * (Cc.row[dec] - pb.decoupled_offset)
                               + Cc.col[dec] - pb.u_index(0) - 3 * stage)
        ids = sp.coo_matrix((np.arange(1, r.size + 1, dtype=float), (r, c)),
                            shape=(3 * H + pb.n_constraints, pb.n_z)).tocsc()
        self.A_perm = ids.data.astype(np.int64) - 1
        self.A_pattern = ids
        # ---- cost: P on the union pattern of the groups (upper triangle)
        Hs = {g: pb.hessian({g: 1.0}) for g in COST_GROUPS}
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
        self.P_pattern = pat
        self.P_rows, self.P_cols = pr, pc
        self.P_strict = np.flatnonzero(pr != pc)
        self.P_group_values = {g: Hm[pr, pc] for g, Hm in Hs.items()}
        self.gradient_maps = {g: pb.gradient_map({g: 1.0}) for g in COST_GROUPS}
        self._build_curvature_scatter()
        self._build_kkt()

    def _build_curvature_scatter(self) -> None:
        """Scatter of the 4x4 curvature blocks on ``(phi_k, u_k)`` into ``P``'s values."""
        pb = self.problem
        H = pb.horizon
        pr, pc = self.P_rows, self.P_cols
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
        self.curvature_scatter = sp.csr_matrix((np.ones(len(rows)), (rows, cols)),
                                               shape=(pr.size, 16 * H))

    def _build_kkt(self) -> None:
        """Fixed sparsity of ``[[P, A'], [A, -diag(1 - active)]]``."""
        n = self.problem.n_z
        A = self.A_pattern
        m = A.shape[0]
        ar = A.indices
        ac = np.repeat(np.arange(n), np.diff(A.indptr))
        self.A_rows = ar
        self.A_cols = ac
        pr, pc = self.P_rows, self.P_cols
        strict = pr != pc
        rows = np.concatenate([pr, pc[strict], n + ar, ac, n + np.arange(m)])
        cols = np.concatenate([pc, pr[strict], ac, n + ar, n + np.arange(m)])
        ids = sp.coo_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)),
                            shape=(n + m, n + m)).tocsc()
        self.K_perm = ids.data.astype(np.int64) - 1
        self.K_indices = ids.indices.copy()
        self.K_indptr = ids.indptr.copy()
        self.K_shape = (n + m, n + m)

    def A_values(self, A: Array, B: Array, decoupled: Array | None = None) -> Array:
        """Values of ``A`` in its pattern for the dynamics Jacobians ``A_k`` (H, 3, 3), ``B_k``.

        ``decoupled``: the ``(m, 3)`` coefficients of the decoupled rows
        (:meth:`~qpguide.guidance.mpc.problem.MPCProblem.decoupled_rows`).
        """
        H = self.problem.horizon
        cvals = self.constraint_values
        if decoupled is not None:
            cvals = cvals.copy()
            cvals[self.decoupled_entries] = decoupled.ravel()[self.decoupled_take]
        vals = np.concatenate([np.ones(3 * H), -A[1:].ravel(), -B.ravel(), cvals])
        return vals[self.A_perm]

    def sym_times(self, upper_values: Array, z: Array) -> Array:
        """``C z`` for the symmetric ``C`` of upper-triangle values on ``P``'s pattern."""
        pr, pc, n = self.P_rows, self.P_cols, self.problem.n_z
        out = np.bincount(pr, upper_values * z[pc], minlength=n).astype(float)
        strict = self.P_strict
        return out + np.bincount(pc[strict], upper_values[strict] * z[pr[strict]], minlength=n)

    def kkt_matrix(self, Pv: Array, Ax: Array, active: Array) -> sp.csc_matrix:
        """The KKT matrix of an active set (``active``: float 0/1 per row of ``A``)."""
        Av = Ax * active[self.A_rows]
        vals = np.concatenate([Pv, Pv[self.P_strict], Av, Av, active - 1.0])
        return sp.csc_matrix((vals[self.K_perm], self.K_indices, self.K_indptr),
                             shape=self.K_shape)

    def A_times(self, Ax: Array, z: Array) -> Array:
        """``A z`` for the values ``Ax`` on ``A``'s pattern."""
        out = np.bincount(self.A_rows, Ax * z[self.A_cols], minlength=self.A_pattern.shape[0])
        return out.astype(float, copy=False)
