"""The LTV MPC's per-step arithmetic compiled (numba): the numpy path's values, less overhead.

The same operations as the numpy code, in its order (no ``fastmath``; the C library's
``sin``, ``cos``; LAPACK's ``dgbsv`` and ``dsyevd`` through ``scipy.linalg.cython_lapack``),
so the same results (``docs/guide/ltv_mpc_speed.md``). :func:`available` is False only
where numba cannot be imported (the solver then runs its numpy path); the compiled code
is cached on disk (``__pycache__`` or ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

try:  # optional
    import llvmlite.binding as llvm_binding  # type: ignore[import-untyped]
    import numba
    from numba.extending import get_cython_function_address
except ImportError:  # pragma: no cover - exercised where numba is not installed
    numba = None  # type: ignore[assignment]

__all__ = ["available", "jit", "step_qp_data", "curvature_step", "kkt_iteration",
           "preview_plan", "csr_times", "cost_values", "active_rows", "shifted_plan",
           "ACCEPTED", "CORRECTED", "REJECTED", "SINGULAR"]

Array = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])

ACCEPTED, CORRECTED, REJECTED, SINGULAR = 0, 1, 2, 3
"""Outcomes of :func:`kkt_iteration`: the optimum; a corrected active set to try; no
solution (non-finite, or the KKT residual too large); the banded LU found the system
singular (the caller tries SuperLU, as :func:`~.active_set.kkt_solve` does)."""


def available() -> bool:
    """Whether numba is installed, so that the solver runs the compiled functions."""
    return numba is not None


def jit(fn: F) -> F:
    """``numba.njit``: cached, IEEE division, no fastmath (``fn`` itself without numba)."""
    if numba is None:
        return fn
    try:
        return cast(F, numba.njit(cache=True, error_model="numpy", nogil=True)(fn))
    except RuntimeError:  # no writable cache location
        return cast(F, numba.njit(cache=False, error_model="numpy", nogil=True)(fn))


_LWORK, _LIWORK = 1 + 6 * 4 + 2 * 4 * 4, 3 + 5 * 4
"""``dsyevd``'s workspace for a 4x4 matrix with eigenvectors (what its query returns)."""


def _lapack(name: str, n_args: int) -> Any:
    """LAPACK's ``name`` (scipy's) for compiled code, bound by symbol name (cacheable)."""
    if numba is None:  # pragma: no cover
        return None
    symbol = f"qpguide_mpc_{name}"
    llvm_binding.add_symbol(symbol, get_cython_function_address("scipy.linalg.cython_lapack",
                                                                name))
    return numba.types.ExternalFunction(symbol, numba.types.void(*[numba.types.voidptr]
                                                                 * n_args))


_dgbsv = _lapack("dgbsv", 10)
_dsyevd = _lapack("dsyevd", 11)


@jit
def _ab_terms(w: float, h: float, series: float, jacobian_series: float
              ) -> tuple[float, float, float, float, float, float]:
    """``a, b`` and their first and second derivatives in ``w`` of one element, as
    :mod:`~qpguide.guidance.mpc.discretisation` computes them (its thresholds
    ``SERIES_THRESHOLD``, ``JACOBIAN_SERIES_THRESHOLD`` are ``series``, ``jacobian_series``)."""
    th = w * h
    th2 = th * th
    ath = abs(th)
    sn = math.sin(th)
    cs = math.cos(th)
    if ath < series:
        a = h * (1.0 - th2 / 6.0 + th2 * th2 / 120.0)
        b = h * th * (0.5 - th2 / 24.0)
    else:
        a = sn / w
        b = (1.0 - cs) / w
    if ath < jacobian_series:
        da = h * h * th * (-1.0 / 3.0 + th2 / 30.0 - th2 * th2 / 840.0)
        db = h * h * (0.5 - th2 / 8.0 + th2 * th2 / 144.0)
        h3 = h * h * h
        dda = h3 * (-1.0 / 3.0 + th2 / 10.0 - th2 * th2 / 168.0)
        ddb = h3 * th * (-0.25 + th2 / 36.0 - th2 * th2 / 960.0)
    else:
        da = (th * cs - sn) / (w * w)
        db = (th * sn - 1.0 + cs) / (w * w)
        dda = (2.0 * sn - 2.0 * th * cs - th2 * sn) / (w * w * w)
        ddb = (th2 * cs - 2.0 * th * sn + 2.0 - 2.0 * cs) / (w * w * w)
    return a, b, da, db, dda, ddb


@jit
def step_qp_data(pose: Array, ubar: Array, h: Array, A_perm: NDArray[np.int64], cvals: Array,
                 series: float, jacobian_series: float, lo_limits: Array, hi_limits: Array,
                 traj: Array, A: Array, B: Array, terms: Array
                 ) -> tuple[Array, Array, Array, Array]:
    """The linearisation about the nominal twists ``ubar`` from ``pose``, and the step's QP data.

    Writes ``traj`` (``xbar_0..xbar_H``), ``A``, ``B`` (zeros off their patterns
    stay) and the curvature ``terms`` of
    :class:`~qpguide.guidance.mpc.discretisation.Linearisation`; returns ``lo =
    [d; lo_limits]``, ``hi = [d; hi_limits]`` (``d_k = xbar_{k+1} - A_k xbar_k -
    B_k ubar_k``, ``A_0 x_0`` moved to the data), ``zbar = [xbar_1..xbar_H,
    ubar]`` and ``A``'s values (:meth:`~.patterns.QPPatterns.A_values`, from the
    limit rows' ``cvals``). ``series``, ``jacobian_series``: the thresholds of
    :mod:`~qpguide.guidance.mpc.discretisation` (arguments: numba would freeze a
    global of another file into its cached code).
    """
    H = ubar.shape[0]
    n_eq = 3 * H
    m = n_eq + lo_limits.size
    lo = np.empty(m)
    hi = np.empty(m)
    traj[0, 0], traj[0, 1], traj[0, 2] = pose[0], pose[1], pose[2]
    for k in range(H):
        vx, vy, w, hk = ubar[k, 0], ubar[k, 1], ubar[k, 2], h[k]
        a, b, da, db, dda, ddb = _ab_terms(w, hk, series, jacobian_series)
        phi = traj[k, 2]
        c, s = math.cos(phi), math.sin(phi)
        dxb = a * vx - b * vy
        dyb = b * vx + a * vy
        traj[k + 1, 0] = traj[k, 0] + (c * dxb - s * dyb)
        traj[k + 1, 1] = traj[k, 1] + (s * dxb + c * dyb)
        traj[k + 1, 2] = phi + w * hk
        A[k, 0, 0] = A[k, 1, 1] = A[k, 2, 2] = 1.0
        A[k, 0, 2] = -s * dxb - c * dyb
        A[k, 1, 2] = c * dxb - s * dyb
        B[k, 0, 0] = c * a - s * b
        B[k, 1, 0] = s * a + c * b
        B[k, 0, 1] = -c * b - s * a
        B[k, 1, 1] = -s * b + c * a
        dxw = da * vx - db * vy
        dyw = db * vx + da * vy
        B[k, 0, 2] = c * dxw - s * dyw
        B[k, 1, 2] = s * dxw + c * dyw
        B[k, 2, 2] = hk
        terms[0, k], terms[1, k], terms[2, k], terms[3, k] = c, s, a, b
        terms[4, k], terms[5, k], terms[6, k], terms[7, k] = da, db, dxb, dyb
        terms[8, k], terms[9, k] = dxw, dyw
        terms[10, k] = dda * vx - ddb * vy
        terms[11, k] = ddb * vx + dda * vy
    for k in range(H):
        for i in range(3):
            # np.einsum's order of the three products: (0 + 2) + 1.
            v = traj[k + 1, i] - (B[k, i, 0] * ubar[k, 0] + B[k, i, 2] * ubar[k, 2]
                                  + B[k, i, 1] * ubar[k, 1])
            if k > 0:
                v -= (A[k, i, 0] * traj[k, 0] + A[k, i, 2] * traj[k, 2]
                      + A[k, i, 1] * traj[k, 1])
            lo[3 * k + i] = hi[3 * k + i] = v
    for i in range(lo_limits.size):
        lo[n_eq + i] = lo_limits[i]
        hi[n_eq + i] = hi_limits[i]
    z = np.empty(6 * H)
    for k in range(H):
        for i in range(3):
            z[3 * k + i] = traj[k + 1, i]
            z[n_eq + 3 * k + i] = ubar[k, i]
    # The values in the order of QPPatterns.A_values, then permuted onto the pattern.
    n_a = 9 * (H - 1)
    vals = np.empty(n_eq + n_a + 9 * H + cvals.size)
    vals[:n_eq] = 1.0
    for k in range(1, H):
        for i in range(3):
            for j in range(3):
                vals[n_eq + 9 * (k - 1) + 3 * i + j] = -A[k, i, j]
    for k in range(H):
        for i in range(3):
            for j in range(3):
                vals[n_eq + n_a + 9 * k + 3 * i + j] = -B[k, i, j]
    vals[n_eq + n_a + 9 * H:] = cvals
    Ax = np.empty(A_perm.size)
    for i in range(A_perm.size):
        Ax[i] = vals[A_perm[i]]
    return lo, hi, z, Ax


@jit
def _clip_psd(M: Array, a: Array, w: Array, work: Array, iwork: NDArray[np.int32],
              ints: NDArray[np.int32], flags: NDArray[np.int8]) -> bool:
    """``M`` (4, 4, symmetric) replaced by ``V max(w, 0) V'``: ``dsyevd`` as ``np.linalg.eigh``
    calls it, the product summed as ``np.einsum`` sums it; False if LAPACK fails."""
    a[:, :] = M  # column-major for LAPACK: the same numbers, M being symmetric
    _dsyevd(flags[0:].ctypes, flags[1:].ctypes, ints[0:].ctypes, a.ctypes, ints[1:].ctypes,
            w.ctypes, work.ctypes, ints[2:].ctypes, iwork.ctypes, ints[3:].ctypes,
            ints[4:].ctypes)
    if ints[4] != 0:
        return False
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for e in range(4):  # a[e, i]: component i of eigenvector e
                acc += a[e, i] * max(w[e], 0.0) * a[e, j]
            M[i, j] = acc
    return True


@jit
def curvature_step(terms: Array, lam: Array, slots: NDArray[np.int64],
                   take: NDArray[np.int64], index: NDArray[np.int64], n_P: int,
                   z_nominal: Array) -> tuple[Array, Array, bool]:
    """:func:`~.curvature.curvature_values` from the terms of :func:`step_qp_data`.

    Returns ``values`` on ``P``'s pattern (``n_P`` entries), ``C zbar`` and whether
    every eigendecomposition succeeded.
    """
    H = lam.shape[0]
    ok = True
    blocks = np.zeros((H, 4, 4))
    work = np.empty(_LWORK)
    iwork = np.empty(_LIWORK, dtype=np.int32)
    ints = np.array([4, 4, _LWORK, _LIWORK, 0], dtype=np.int32)
    flags = np.array([ord("V"), ord("L")], dtype=np.int8)
    a_scratch = np.empty((4, 4))
    w_scratch = np.empty(4)
    for k in range(H):
        c, s, a, b = terms[0, k], terms[1, k], terms[2, k], terms[3, k]
        da, db, dxb, dyb = terms[4, k], terms[5, k], terms[6, k], terms[7, k]
        dxw, dyw, dxww, dyww = terms[8, k], terms[9, k], terms[10, k], terms[11, k]
        l0, l1 = lam[k, 0], lam[k, 1]
        p1 = c * l0 + s * l1
        p2 = -s * l0 + c * l1
        # Minus the Hessian of lam' F (the Lagrangian term of the rows x_{k+1} - F).
        blk = blocks[k]
        blk[0, 0] = p1 * dxb + p2 * dyb  # -(-(...)): the same bits
        blk[0, 1] = blk[1, 0] = -(p2 * a - p1 * b)
        blk[0, 2] = blk[2, 0] = -(-p2 * b - p1 * a)
        blk[0, 3] = blk[3, 0] = -(p2 * dxw - p1 * dyw)
        blk[1, 3] = blk[3, 1] = -(p1 * da + p2 * db)
        blk[2, 3] = blk[3, 2] = -(-p1 * db + p2 * da)
        blk[3, 3] = -(p1 * dxww + p2 * dyww)
        if k == 0:  # phi_0 is data, not a variable
            for i in range(4):
                blk[0, i] = blk[i, 0] = 0.0
        if not _clip_psd(blk, a_scratch, w_scratch, work, iwork, ints, flags):
            ok = False
        if k == 0:
            for i in range(4):
                blk[0, i] = blk[i, 0] = 0.0
    values = np.zeros(n_P)
    flat = blocks.ravel()
    for i in range(slots.size):
        values[slots[i]] = flat[take[i]]
    c_zbar = np.zeros(z_nominal.size)
    for k in range(H):
        for i in range(4):
            if k == 0 and i == 0:
                continue
            # np.einsum's order of the four products: (0 + 2) + (1 + 3).
            t0 = blocks[k, i, 0] * z_nominal[index[k, 0]]
            t1 = blocks[k, i, 1] * z_nominal[index[k, 1]]
            t2 = blocks[k, i, 2] * z_nominal[index[k, 2]]
            t3 = blocks[k, i, 3] * z_nominal[index[k, 3]]
            c_zbar[index[k, i]] = (t0 + t2) + (t1 + t3)
    return values, c_zbar, ok


@jit
def kkt_iteration(Pv: Array, Ax: Array, q: Array, lo: Array, hi: Array,
                  eq: NDArray[np.bool_], upper: NDArray[np.bool_], lower: NDArray[np.bool_],
                  scale: float, order: NDArray[np.int64], entries: NDArray[np.int64],
                  index: NDArray[np.int64], kl: int, ku: int, ld: int,
                  K_perm: NDArray[np.int64], P_strict: NDArray[np.int64],
                  A_rows: NDArray[np.int64], A_cols: NDArray[np.int64],
                  K_indices: NDArray[np.int32], K_indptr: NDArray[np.int32], n: int,
                  residual_tol: float, sol: Array) -> int:
    """One pass of :func:`~.active_set.active_set_solution`'s loop, into ``sol`` (``z``, then the
    multipliers).

    The band form is :meth:`~.patterns.QPPatterns.band_system`'s; ``scale < 0``:
    the sign tolerance scales with the multipliers. Returns :data:`ACCEPTED`,
    :data:`CORRECTED` (``upper`` and ``lower`` corrected in place),
    :data:`REJECTED`, :data:`SINGULAR`, or ``-info`` if LAPACK refused an argument.
    """
    m = lo.size
    nk = n + m
    act = np.empty(m)
    for i in range(m):
        act[i] = 1.0 if (eq[i] or upper[i] or lower[i]) else 0.0
    n_P, n_s, n_A = Pv.size, P_strict.size, Ax.size
    vals = np.empty(n_P + n_s + 2 * n_A + m)
    vals[:n_P] = Pv
    for i in range(n_s):
        vals[n_P + i] = Pv[P_strict[i]]
    for i in range(n_A):
        av = Ax[i] * act[A_rows[i]]
        vals[n_P + n_s + i] = av
        vals[n_P + n_s + n_A + i] = av
    for i in range(m):
        vals[n_P + n_s + 2 * n_A + i] = act[i] - 1.0
    values = np.empty(K_perm.size)
    for i in range(K_perm.size):
        values[i] = vals[K_perm[i]]
    rhs = np.empty(nk)
    for i in range(n):
        rhs[i] = -q[i]
    for i in range(m):
        rhs[n + i] = (hi[i] if (upper[i] or eq[i]) else lo[i]) * act[i]
    n_b = order.size
    ab = np.zeros(n_b * ld)
    for i in range(entries.size):
        ab[index[i]] = values[entries[i]]
    x = np.empty(n_b)
    for i in range(n_b):
        x[i] = rhs[order[i]]
    ints = np.array([n_b, kl, ku, 1, ld, n_b, 0], dtype=np.int32)
    ipiv = np.empty(max(n_b, 1), dtype=np.int32)
    _dgbsv(ints[0:].ctypes, ints[1:].ctypes, ints[2:].ctypes, ints[3:].ctypes, ab.ctypes,
           ints[4:].ctypes, ipiv.ctypes, x.ctypes, ints[5:].ctypes, ints[6:].ctypes)
    info = ints[6]
    if info > 0:
        return SINGULAR
    if info < 0:
        return int(info)
    sol[:] = 0.0
    for i in range(n_b):
        sol[order[i]] = x[i]
    for i in range(nk):
        if not math.isfinite(sol[i]):
            return REJECTED
    # The residual K sol - rhs, K in CSC order as scipy multiplies it.
    Ks = np.zeros(nk)
    for j in range(nk):
        xj = sol[j]
        for p in range(K_indptr[j], K_indptr[j + 1]):
            Ks[K_indices[p]] += values[p] * xj
    res = 0.0
    rmax = 0.0
    for i in range(nk):
        res = max(res, abs(Ks[i] - rhs[i]))
        rmax = max(rmax, abs(rhs[i]))
    if not res <= residual_tol * (1.0 + rmax):
        return REJECTED
    Az = np.zeros(m)
    for i in range(n_A):
        Az[A_rows[i]] += Ax[i] * sol[A_cols[i]]
    s = scale
    if s < 0.0:
        ymax = 0.0
        for i in range(m):
            ymax = max(ymax, abs(sol[n + i]))
        s = 1e-9 * (1.0 + ymax)
    changed = False
    for i in range(m):
        tol = 1e-9 * (1.0 + abs(hi[i]))
        lam = sol[n + i]
        if act[i] == 0.0:
            if Az[i] > hi[i] + tol:
                upper[i] = True
                changed = True
            elif Az[i] < lo[i] - tol:
                lower[i] = True
                changed = True
        else:
            if upper[i] and lam < -s:
                upper[i] = False
                changed = True
            if lower[i] and lam > s:
                lower[i] = False
                changed = True
    return CORRECTED if changed else ACCEPTED


@jit
def preview_plan(r: Array, phid: Array, phi0: float, h: Array, rdot: Array, phidot: Array,
                 series: float) -> tuple[Array, Array, bool]:
    """The unwrapped heading, the feed-forward plan and whether the samples are finite, as
    :meth:`~..problem.MPCProblem.preview` computes them (``phi0``: the heading at ``k = 0``)."""
    n = phid.size
    phi = np.empty(n)
    phi[0] = phi0
    two_pi = 2.0 * math.pi
    for k in range(1, n):
        w = np.fmod(phid[k] - phid[k - 1] + math.pi, two_pi)
        if w <= 0.0:
            w += two_pi
        phi[k] = phi[k - 1] + (w - math.pi)
    twist = np.empty((n - 1, 3))
    for k in range(n - 1):
        d0 = r[k + 1, 0] - r[k, 0]
        d1 = r[k + 1, 1] - r[k, 1]
        w = (phi[k + 1] - phi[k]) / h[k]
        th = w * h[k]
        th2 = th * th
        if abs(th) < series:
            a = h[k] * (1.0 - th2 / 6.0 + th2 * th2 / 120.0)
            b = h[k] * th * (0.5 - th2 / 24.0)
        else:
            a = math.sin(th) / w
            b = (1.0 - math.cos(th)) / w
        c, s = math.cos(phi[k]), math.sin(phi[k])
        dxb = c * d0 + s * d1
        dyb = -s * d0 + c * d1
        det = a * a + b * b
        twist[k, 0] = (a * dxb + b * dyb) / det
        twist[k, 1] = (a * dyb - b * dxb) / det
        twist[k, 2] = w
    # One sum is finite iff every term is (an overflow deserves the check too).
    total = 0.0
    for k in range(n):
        total += r[k, 0] + r[k, 1] + rdot[k, 0] + rdot[k, 1] + phidot[k]
    for k in range(n - 1):
        total += twist[k, 0] + twist[k, 1] + twist[k, 2]
    return phi, twist, math.isfinite(total)


@jit
def cost_values(Gp: Array, P_groups: Array, g0: int, g1: int, g2: int, w0: float, w1: float,
                w2: float, q_curv: Array, P_curv: Array) -> tuple[Array, Array]:
    """``P``'s values and ``q`` of the weights ``w0, w1, w2`` of the groups ``g0, g1, g2``, summed
    in the solver's order, with the curvature's ``P_curv``, ``q_curv`` (empty: none)."""
    n_P = P_groups.shape[1]
    Pv = np.empty(n_P)
    for i in range(n_P):
        v = w0 * P_groups[g0, i]
        v = v + w1 * P_groups[g1, i]
        v = v + w2 * P_groups[g2, i]
        if P_curv.size:
            v = v + P_curv[i]
        Pv[i] = v
    n = Gp.size // P_groups.shape[0]
    q = np.empty(n)
    for i in range(n):
        v = w0 * Gp[g0 * n + i]
        v = v + w1 * Gp[g1 * n + i]
        v = v + w2 * Gp[g2 * n + i]
        if q_curv.size:
            v = v - q_curv[i]
        q[i] = v
    return Pv, q


@jit
def active_rows(y: Array, equality: NDArray[np.bool_]) -> tuple[NDArray[np.bool_],
                                                                NDArray[np.bool_]]:
    """The inequality rows active at their upper, lower bound (:func:`.active_set.active_scale`)."""
    m = y.size
    ymax = 0.0
    for i in range(m):
        ymax = max(ymax, abs(y[i]))
    scale = 1e-9 * (1.0 + ymax)
    upper = np.zeros(m, dtype=np.bool_)
    lower = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        if not equality[i]:
            upper[i] = y[i] > scale
            lower[i] = y[i] < -scale
    return upper, lower


@jit
def shifted_plan(offsets: Array, elapsed: float, twists: Array, feedforward: Array) -> Array:
    """The plan made ``elapsed`` [s] ago at the grid times of now (the controller's guess)."""
    H = twists.shape[0]
    out = feedforward.copy()
    for k in range(H):
        j = np.searchsorted(offsets, elapsed + offsets[k] + 1e-9, side="right") - 1
        if j < H:
            out[k] = twists[j]
    return out


@jit
def csr_times(indptr: NDArray[np.int32], indices: NDArray[np.int32], data: Array, x: Array
              ) -> Array:
    """``M x`` for the CSR matrix ``(data, indices, indptr)``, summed as scipy sums it."""
    n = indptr.size - 1
    out = np.empty(n)
    for i in range(n):
        acc = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            acc += data[p] * x[indices[p]]
        out[i] = acc
    return out
