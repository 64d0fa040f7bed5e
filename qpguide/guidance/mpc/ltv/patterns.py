"""Fixed sparsity of the LTV MPC's QP, computed once per problem (:class:`QPPatterns`), with
the permutations that scatter a step's values into it: ``A = [E; C]`` (the linearised
dynamics ``x_{k+1} - A_k x_k - B_k u_k`` over the limit rows ``C``), ``P`` (the groups'
Hessians and the curvature blocks on ``(phi_k, u_k)``, upper triangle), and the KKT matrix
``[[P, A'], [A, -diag(1 - active)]]`` of an active set in banded form."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide.guidance.mpc.problem import GROUPS, MPCProblem

__all__ = ["QPPatterns", "BandSystem", "BAND_CACHE"]

Array = NDArray[np.float64]
Index = NDArray[Any]

BAND_CACHE = 16
"""Band forms of this many active sets are kept per problem (:meth:`QPPatterns.band_system`)."""


@dataclass(frozen=True)
class BandSystem:
    """The KKT system of one active set in LAPACK band storage (:meth:`QPPatterns.band_system`).

    ``order``: the KKT unknowns kept (``z`` and the active rows' multipliers) in
    band order; ``entries``: the stored KKT entries between them (in the order of
    :meth:`QPPatterns.kkt_values`), ``index``: where each goes in the flattened
    band array ``(len(order), ld)`` (LAPACK's Fortran-ordered ``AB``, transposed);
    ``kl``, ``ku``: the bandwidths; ``ld = 2 kl + ku + 1``.
    """

    order: NDArray[Any]
    entries: NDArray[Any]
    index: NDArray[Any]
    kl: int
    ku: int
    ld: int


class QPPatterns:
    """Sparsity patterns and scatter permutations of one MPC problem (module docstring).

    ``A_pattern``, ``P_pattern`` (upper triangle) hold placeholder values;
    ``A.data = vals[A_perm]`` for ``vals`` in the order of :meth:`A_values`;
    ``P_group_values``: each group's Hessian on ``P``'s pattern, ``gradient_maps``
    its ``G`` (``q = G p`` at ``z = 0``); ``values[curvature_slots] =
    blocks.ravel()[curvature_take]`` puts the ``(H, 4, 4)`` curvature blocks on
    the variables ``curvature_index`` (``phi_0``, data: index 0, zero) into ``P``.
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
        # ---- cost: P on the union pattern of the groups and the curvature (upper triangle)
        Hs = {g: pb.hessian({g: 1.0}) for g in GROUPS}
        mask = np.triu((np.abs(Hs["position"]) + np.abs(Hs["heading"]) + np.abs(Hs["rate"])) > 0)
        mask |= np.eye(pb.n_z, dtype=bool)
        # The variables of each curvature block: phi_k (-1: phi_0 is data), u_k.
        blocks = [[-1 if k == 0 else pb.x_index(k) + 2] + [pb.u_index(k) + i for i in range(3)]
                  for k in range(H)]
        for idx in blocks:
            for a in idx:
                for b in idx:
                    if 0 <= a <= b:
                        mask[a, b] = True
        pat = sp.csc_matrix(mask.astype(float))
        pat.sort_indices()
        pr = pat.indices
        pc = np.repeat(np.arange(pb.n_z), np.diff(pat.indptr))
        self.P_pattern = pat
        self.P_rows, self.P_cols = pr, pc
        self.P_strict = np.flatnonzero(pr != pc)
        self.P_group_values = {g: Hm[pr, pc] for g, Hm in Hs.items()}
        self.gradient_maps = {g: pb.gradient_map({g: 1.0}) for g in GROUPS}
        self._build_curvature_scatter(blocks)
        self._build_kkt()

    def _build_curvature_scatter(self, blocks: list[list[int]]) -> None:
        """``curvature_slots``, ``curvature_take``, ``curvature_index`` of the blocks' variables."""
        H = self.problem.horizon
        where = {(int(a), int(b)): i
                 for i, (a, b) in enumerate(zip(self.P_rows, self.P_cols, strict=True))}
        # Block 0 lacks phi_0's row and column; the others take the same entries as block 1.
        take0 = [4 * a + b for a in range(1, 4) for b in range(4) if a <= b]
        take1 = [4 * a + b for a in range(4) for b in range(4) if a <= b]
        slots = [where[(blocks[k][t // 4], blocks[k][t % 4])]
                 for k in range(H) for t in (take0 if k == 0 else take1)]
        self.curvature_index = np.maximum(np.array(blocks, dtype=np.int64), 0)
        self.curvature_slots = np.array(slots, dtype=np.int64)
        self.curvature_take = np.array(take0 + [16 * k + t for k in range(1, H) for t in take1],
                                       dtype=np.int64)

    def _build_kkt(self) -> None:
        """Fixed sparsity of ``[[P, A'], [A, -diag(1 - active)]]``, and its band form."""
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
        self.K_cols = np.repeat(np.arange(n + m), np.diff(self.K_indptr))
        self._build_band()

    def _build_band(self) -> None:
        """``band_order``: a stage-wise order of the KKT unknowns that makes the KKT matrix banded.

        Stage ``k`` holds ``u_k``, the dynamics row ``k`` and ``x_{k+1}``, and
        each limit row belongs to the last stage whose twist it holds: the band
        is about two stages wide whatever the horizon, so a banded LU (LAPACK
        ``gbsv``) factorises it in ``O(H)``. Of the 24 orders of the four kinds
        of unknowns within a stage, the one of the smallest band is kept.
        """
        import itertools

        pb = self.problem
        H, n = pb.horizon, pb.n_z
        nk = self.K_shape[0]
        stage = np.empty(nk, dtype=np.int64)
        kind = np.empty(nk, dtype=np.int64)
        stage[:3 * H] = np.arange(3 * H) // 3  # x_{k+1} at 3k..3k+2
        kind[:3 * H] = 3
        stage[3 * H:n] = np.arange(3 * H) // 3  # u_k
        kind[3 * H:n] = 0
        stage[n:n + self.n_eq] = np.arange(self.n_eq) // 3  # dynamics row k
        kind[n:n + self.n_eq] = 2
        limit = self.A_rows >= self.n_eq
        rows_c = self.A_rows[limit] - self.n_eq
        last = np.full(pb.n_constraints, -1, dtype=np.int64)
        np.maximum.at(last, rows_c, (self.A_cols[limit] - 3 * H) // 3)
        stage[n + self.n_eq:] = np.maximum(last, 0)
        kind[n + self.n_eq:] = 1
        Kr, Kc = self.K_indices, self.K_cols
        best: tuple[int, int, int, NDArray[Any]] | None = None
        # The band of the whole system, and of the system of the equality rows alone (no limit
        # active: the common case, whose inactive rows kkt_solve leaves out).
        eq_only = (Kr < n + self.n_eq) & (Kc < n + self.n_eq)
        for rank in itertools.permutations(range(4)):
            order = np.lexsort((np.arange(nk), np.asarray(rank)[kind], stage))
            pos = np.empty(nk, dtype=np.int64)
            pos[order] = np.arange(nk)
            cost = 0
            for sel in (slice(None), eq_only):
                d = pos[Kr[sel]] - pos[Kc[sel]]
                kl, ku = int(np.max(d)), int(np.max(-d))
                cost += kl * (kl + ku + 1)
            if best is None or cost < best[0]:
                best = (cost, kl, ku, order)
        assert best is not None
        order = best[3]
        self.band_order = order
        self._K = sp.csc_matrix((np.zeros(self.K_perm.size), self.K_indices, self.K_indptr),
                                shape=self.K_shape)
        """The residual check multiplies by the KKT matrix in its own order: one CSC object
        whose values every check replaces (:meth:`kkt_times`), never rebuilt."""
        self._bands: dict[bytes, BandSystem] = {}

    def band_system(self, active: Index | None = None) -> BandSystem:
        """The band form of the KKT system of the rows ``active`` (None: all rows), in
        :attr:`band_order`; kept for the last :data:`BAND_CACHE` active sets."""
        n = self.problem.n_z
        nk = self.K_shape[0]
        key = b"" if active is None else active.tobytes()  # one byte per row: cheaper than packed
        band = self._bands.get(key)
        if band is not None:
            return band
        keep = np.ones(nk, dtype=bool)
        if active is not None:
            keep[n:] = active
        order = self.band_order[keep[self.band_order]]
        pos = np.full(nk, -1, dtype=np.int64)
        pos[order] = np.arange(order.size)
        Kr, Kc = self.K_indices, self.K_cols
        entries = np.flatnonzero(keep[Kr] & keep[Kc])
        bi, bj = pos[Kr[entries]], pos[Kc[entries]]
        kl = int(np.max(bi - bj))
        ku = int(np.max(bj - bi))
        ld = 2 * kl + ku + 1
        # LAPACK: AB(kl + ku + i - j, j) = K(i, j) (0-based), AB Fortran-ordered (ld, n).
        band = BandSystem(order, entries, bj * ld + (kl + ku + bi - bj), kl, ku, ld)
        if len(self._bands) >= BAND_CACHE:
            self._bands.pop(next(iter(self._bands)))
        self._bands[key] = band
        return band

    def kkt_values(self, Pv: Array, Ax: Array, active: Array) -> Array:
        """Values of the KKT matrix of an active set, in the order of its CSC pattern."""
        Av = Ax * active[self.A_rows]
        vals = np.concatenate([Pv, Pv[self.P_strict], Av, Av, active - 1.0])
        out: Array = vals[self.K_perm]
        return out

    def kkt_times(self, values: Array, x: Array) -> Array:
        """``K x`` for the KKT values ``values`` (:meth:`kkt_values`)."""
        K = self._K
        K.data = values
        out: Array = K @ x
        return out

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

    def A_times(self, Ax: Array, z: Array) -> Array:
        """``A z`` for the values ``Ax`` on ``A``'s pattern."""
        out = np.bincount(self.A_rows, Ax * z[self.A_cols], minlength=self.A_pattern.shape[0])
        return out.astype(float, copy=False)
