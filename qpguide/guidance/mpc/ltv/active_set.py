"""Exact solutions of the LTV MPC's QP from an active set: one LU of its KKT system.

OSQP's relative termination leaves errors in the low-priority directions that the closed
loop integrates (0.15 m of drift in 2 s on a feasible lemniscate, OSQP "solved"). The KKT
system of a guessed active set is solved exactly (a banded LU, ``O(H)``; SuperLU if that
finds it singular) and accepted only if it is solved, feasible and its multipliers have
the right signs: the convex QP's optimum. Rejected sets are corrected a bounded number
of times.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from scipy.linalg import lapack

from qpguide.guidance.mpc.ltv import compiled
from qpguide.guidance.mpc.ltv.patterns import QPPatterns

__all__ = ["active_set_solution", "active_scale", "ActiveSetResult", "SHORTCUT_CORRECTIONS",
           "KKT_RESIDUAL_TOL", "kkt_solve", "independent_rows", "MAX_REDUCTIONS",
           "DEPENDENCE_TOL"]

Array = NDArray[np.float64]
Index = NDArray[Any]

SHORTCUT_CORRECTIONS = 3
"""Active-set corrections tried before a guess is given up."""

MAX_REDUCTIONS = 2
"""Times a singular active set may be reduced to independent rows in one solve
(:func:`independent_rows`); each reduction adds a pass."""

DEPENDENCE_TOL = 1e-9
"""An active row whose part independent of the other active rows is below this fraction of
the largest is dependent (:func:`independent_rows`)."""

KKT_RESIDUAL_TOL = 1e-8
"""A KKT solve counts only if ``max|K sol - rhs| <= KKT_RESIDUAL_TOL (1 + max|rhs|)`` (SuperLU
can report an illegal argument of a triangular solve and still return a finite vector)."""


_GBSV = lapack.get_lapack_funcs("gbsv", dtype=np.float64)


def kkt_solve(patterns: QPPatterns, values: Array, rhs: Array, active: Index | None = None,
              superlu: bool = True) -> Array | None:
    """The solution of the KKT system of ``values`` (:meth:`~.QPPatterns.kkt_values`), unchecked:
    a banded LU of the ``active`` rows (None: all; the others' multipliers are zero), else
    (with ``superlu``) SuperLU on the whole system; ``None`` if singular."""
    nk = rhs.size
    band = patterns.band_system(active)
    sol = np.zeros(nk)
    ab = np.zeros((band.order.size, band.ld))  # its transpose: Fortran-ordered band storage
    ab.ravel()[band.index] = values[band.entries]
    _, _, x, info = _GBSV(band.kl, band.ku, ab.T, rhs[band.order], overwrite_ab=True,
                          overwrite_b=True)
    if info == 0:
        sol[band.order] = x
        return sol
    if info < 0:  # an argument LAPACK refused: a bug, not a singular set
        raise ValueError(f"gbsv: argument {-info} is illegal")
    if not superlu:
        return None
    K = sp.csc_matrix((values, patterns.K_indices, patterns.K_indptr), shape=patterns.K_shape)
    try:
        out: Array = spla.splu(K).solve(rhs)
    except RuntimeError:  # singular active set
        return None
    return out


def _solves(patterns: QPPatterns, values: Array, sol: Array, rhs: Array) -> bool:
    """Whether ``sol`` solves ``K sol = rhs`` to :data:`KKT_RESIDUAL_TOL`."""
    residual = float(np.abs(patterns.kkt_times(values, sol) - rhs).max())
    return residual <= KKT_RESIDUAL_TOL * (1.0 + float(np.abs(rhs).max()))


def _kkt_system(patterns: QPPatterns, Pv: Array, q: Array, Ax: Array, lo: Array, hi: Array,
                eq: Index, upper: Index, lower: Index) -> tuple[Array, Array]:
    """The KKT values and right-hand side of the active set ``eq | upper | lower``."""
    actf = (eq | upper | lower).astype(float)
    values = patterns.kkt_values(Pv, Ax, actf)
    return values, np.concatenate([-q, np.where(upper | eq, hi, lo) * actf])


def active_scale(y: Array) -> float:
    """Multipliers beyond this magnitude mark a row active (relative to the largest)."""
    return 1e-9 * (1.0 + float(np.abs(y).max()))


def active_set_solution(patterns: QPPatterns, Pv: Array, q: Array, Ax: Array, lo: Array,
                        hi: Array, upper: Index, lower: Index, scale: float | None,
                        corrections: int = 0, *, equality: Index | None = None,
                        compiled: bool = False) -> tuple[Array, Array] | None:
    """``(z, lambda)`` of the active set ``upper | lower | equality`` (default ``lo == hi``) of
    the QP ``Pv, q, Ax, lo, hi``, if feasible (to ``1e-9 (1 + |hi|)``), with multipliers of
    the right signs (to ``scale``, None: scaled with them) and solving its KKT system to
    :data:`KKT_RESIDUAL_TOL`; else None. A rejected set is corrected (violated rows added,
    wrong signs dropped) and solved again up to ``corrections`` times: this changes how
    often, never what, is accepted. ``compiled``: by :func:`.compiled.kkt_iteration`.
    """
    eq = lo == hi if equality is None else equality
    passes, reductions = corrections + 1, 0
    while passes > 0:
        passes -= 1
        act = eq | upper | lower
        if compiled:
            out = _compiled_pass(patterns, Pv, q, Ax, lo, hi, eq, upper, lower, scale, act)
        else:
            out = _numpy_pass(patterns, Pv, q, Ax, lo, hi, eq, upper, lower, scale, act, False)
        if out is None or not out[0]:
            # Singular (by the banded LU) or rejected: at a degenerate vertex (more rows at
            # their bounds than the twists they hold, as four wheels of a regular 4-gon at
            # once) the rows that depend on the others are left out and the set solved again.
            reduced = (independent_rows(patterns, Pv, q, Ax, lo, hi, eq, upper, lower)
                       if reductions < MAX_REDUCTIONS else None)
            if reduced is not None:
                upper, lower = reduced
                reductions += 1
                passes += 1
                continue
            if out is not None:
                return None
            # No dependent rows: the singular banded system by SuperLU.
            out = _numpy_pass(patterns, Pv, q, Ax, lo, hi, eq, upper, lower, scale, act, True)
            if out is None or not out[0]:
                return None
        if out[1] is None:
            return out[2], out[3]
        upper, lower = out[2], out[3]
    return None


def _numpy_pass(patterns: QPPatterns, Pv: Array, q: Array, Ax: Array, lo: Array, hi: Array,
                eq: Index, upper: Index, lower: Index, scale: float | None, act: Index,
                superlu: bool) -> tuple[bool, Any, Index, Index] | None:
    """One pass of :func:`active_set_solution` in numpy, as :func:`_compiled_pass` returns it."""
    n = patterns.problem.n_z
    values, rhs = _kkt_system(patterns, Pv, q, Ax, lo, hi, eq, upper, lower)
    sol = kkt_solve(patterns, values, rhs, act, superlu=superlu)
    if sol is None:
        return None
    if not np.isfinite(sol).all() or not _solves(patterns, values, sol, rhs):
        return False, None, upper, lower
    z = sol[:n]
    lam = sol[n:]
    Az = patterns.A_times(Ax, z)
    tol = 1e-9 * (1.0 + np.abs(hi))
    above = ~act & (Az > hi + tol)
    below = ~act & (Az < lo - tol)
    s = active_scale(lam) if scale is None else scale
    drop_upper = upper & (lam < -s)
    drop_lower = lower & (lam > s)
    if not np.count_nonzero(above | below | drop_upper | drop_lower):
        return True, None, z, lam
    return True, True, (upper & ~drop_upper) | above, (lower & ~drop_lower) | below


def independent_rows(patterns: QPPatterns, Pv: Array, q: Array, Ax: Array, lo: Array,
                     hi: Array, eq: Index, upper: Index, lower: Index
                     ) -> tuple[Index, Index] | None:
    """The active set without active inequality rows that depend on the other active rows.

    Only the active limit rows can be dependent (the dynamics rows hold the
    poses): a QR factorisation with column pivoting of their transpose (the
    equality rows projected out) finds those beyond its numerical rank. Of the
    multipliers' family (``lambda_d + t``, ``lambda_i - t c_i`` for ``d = sum_i c_i
    r_i``), the member with the right signs nearest to ``t = 0`` is kept, and the
    row whose multiplier it zeroes is left out instead of ``d``
    (``docs/guide/ltv_mpc_speed.md``). None if no active row depends on the others.
    """
    from scipy.linalg import lstsq, qr

    n_eq, n = patterns.n_eq, patterns.problem.n_z
    act = eq | upper | lower
    act[:n_eq] = False  # the dynamics rows: independent (docstring)
    rows = np.flatnonzero(act)
    ineq = rows[~eq[rows]]
    if ineq.size == 0:
        return None
    pos = np.full(act.size, -1)
    pos[rows] = np.arange(rows.size)
    mask = pos[patterns.A_rows] >= 0
    M = np.zeros((rows.size, n))
    M[pos[patterns.A_rows[mask]], patterns.A_cols[mask]] = Ax[mask]
    Mi = M[pos[ineq]]
    fixed = M[pos[rows[eq[rows]]]]
    if fixed.size:
        U, sv, _ = np.linalg.svd(fixed.T, full_matrices=False)
        basis = U[:, sv > DEPENDENCE_TOL * sv.max()]
        Mi = Mi - (Mi @ basis) @ basis.T
    _, R, piv = qr(Mi.T, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.count_nonzero(d > DEPENDENCE_TOL * d.max())) if d.size and d.max() > 0 else 0
    if rank == ineq.size:
        return None
    drop, keep = ineq[piv[rank:]], ineq[piv[:rank]]
    up, low = upper.copy(), lower.copy()
    up[drop] = False
    low[drop] = False
    # The member t = 0 of the multipliers, from the reduced set's KKT system.
    act = eq | up | low
    values, rhs = _kkt_system(patterns, Pv, q, Ax, lo, hi, eq, up, low)
    sol = kkt_solve(patterns, values, rhs, act, superlu=False)
    if sol is None or not np.isfinite(sol).all():
        return up, low
    lam = sol[n:]
    # c: each dropped row as a combination of the kept ones (the rows as Mi holds them).
    c = lstsq(Mi[piv[:rank]].T, Mi[piv[rank:]].T)[0]
    sign_keep = np.where(upper[keep], 1.0, -1.0)  # upper rows: lambda >= 0, lower: <= 0
    for j, row in enumerate(drop):
        sd = 1.0 if upper[row] else -1.0
        lo_t, hi_t = (0.0, math.inf) if sd > 0 else (-math.inf, 0.0)
        # sign_i (lam_i - t c_i) >= 0 for every kept row i it combines.
        a = sign_keep * lam[keep]
        b = sign_keep * c[:, j]
        zero_at = np.full(keep.size, math.nan)
        nz = np.abs(c[:, j]) > DEPENDENCE_TOL * max(1.0, float(np.abs(c[:, j]).max()))
        zero_at[nz] = a[nz] / b[nz]
        for r in np.flatnonzero(nz):
            if b[r] > 0:
                hi_t = min(hi_t, zero_at[r])
            else:
                lo_t = max(lo_t, zero_at[r])
        if lo_t > hi_t or lo_t <= 0.0 <= hi_t:
            continue  # no member with the right signs, or t = 0 has them
        t = lo_t if lo_t > 0.0 else hi_t  # the nearest to t = 0
        i = int(np.flatnonzero(nz)[np.argmin(np.abs(zero_at[nz] - t))])
        out = keep[i]
        up[out] = low[out] = False
        up[row], low[row] = bool(upper[row]), bool(lower[row])
        lam[out] = 0.0  # (other dependencies that combine it see it left out)
    return up, low


def _compiled_pass(patterns: QPPatterns, Pv: Array, q: Array, Ax: Array, lo: Array,
                   hi: Array, eq: Index, upper: Index, lower: Index, scale: float | None,
                   act: Index) -> tuple[bool, Any, Index, Index] | None:
    """One pass of :func:`active_set_solution` by :func:`.compiled.kkt_iteration`.

    ``(False, ...)``: no solution; ``(True, None, z, lam)``: the optimum;
    ``(True, True, upper, lower)``: the corrected set; None: singular.
    """
    n = patterns.problem.n_z
    band = patterns.band_system(act)
    sol = np.empty(n + lo.size)
    up, low = upper.copy(), lower.copy()
    code = compiled.kkt_iteration(
        Pv, Ax, q, lo, hi, eq, up, low, -1.0 if scale is None else scale, band.order,
        band.entries, band.index, band.kl, band.ku, band.ld, patterns.K_perm,
        patterns.P_strict, patterns.A_rows, patterns.A_cols, patterns.K_indices,
        patterns.K_indptr, n, KKT_RESIDUAL_TOL, sol)
    if code == compiled.ACCEPTED:
        return True, None, sol[:n], sol[n:]
    if code == compiled.CORRECTED:
        return True, True, up, low
    if code == compiled.REJECTED:
        return False, None, up, low
    if code < 0:  # an argument LAPACK refused: a bug, not a singular set
        raise ValueError(f"gbsv: argument {-code} is illegal")
    return None


class ActiveSetResult:
    """A QP solution from a guessed active set, shaped like OSQP's (``x``, ``y``, ``info``)."""

    info = SimpleNamespace(status="solved", status_val=osqp.SolverStatus.OSQP_SOLVED, iter=0)

    def __init__(self, x: Array, y: Array) -> None:
        self.x = x
        self.y = y
