"""The LTV MPC's QP condensed onto the twists and solved densely by DAQP (``solver="daqp"``).

The linearised dynamics give ``x = Gamma u + chi`` (``Gamma_{k+1, j} = A_k Gamma_{k, j}``,
``Gamma_{k+1, k} = B_k``), so ``z = T u + t`` with ``T = [Gamma; I]``, ``t = [chi; 0]``: the
dense QP ``min 1/2 u' (T' P T) u + (T' (P t + q))' u`` s.t. ``lo <= C_u u <= hi`` in the
``3 H`` twists (``O(H^3)`` to form: faster at short horizons only). The multipliers are the
sparse QP's: the limits' are DAQP's, the dynamics' follow by a backward recursion.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import OptionError
from qpguide.guidance.mpc.ltv.compiled import jit
from qpguide.guidance.mpc.ltv.patterns import QPPatterns
from qpguide.limits import solver_bounds

__all__ = ["condensed_qp", "condensed_solve", "dynamics_multipliers", "daqp_settings"]

Array = NDArray[np.float64]


@jit
def condensed_qp(A: Array, B: Array, deq: Array, Pv: Array, P_rows: NDArray[np.integer[Any]],
                 P_cols: NDArray[np.integer[Any]], q: Array
                 ) -> tuple[Array, Array, Array, Array]:
    """The condensed QP: ``T' P T`` (symmetrised), ``T' (P t + q)``, ``Gamma`` and ``chi``.

    ``A, B`` (H, 3, 3): the dynamics' Jacobians (``A_0`` unused: its term is in
    ``d_0``); ``deq``: ``d_0..d_{H-1}``; ``Pv, P_rows, P_cols``: ``P``'s upper
    triangle; ``q``: the linear cost.
    """
    H = B.shape[0]
    nx = 3 * H
    G = np.zeros((nx, nx))
    chi = np.zeros(nx)
    for k in range(H):
        for i in range(3):
            r = 3 * k + i
            chi[r] = deq[r]
            for j in range(3):
                G[r, 3 * k + j] = B[k, i, j]
            if k > 0:
                for m in range(3):
                    a = A[k, i, m]
                    if a != 0.0:
                        chi[r] += a * chi[3 * k - 3 + m]
                        for c in range(3 * k):
                            G[r, c] += a * G[3 * k - 3 + m, c]
    # P T and P t, P from its upper triangle; T = [Gamma; I], t = [chi; 0].
    PT = np.zeros((2 * nx, nx))
    Pt = np.zeros(2 * nx)
    for e in range(Pv.size):
        r, c, v = int(P_rows[e]), int(P_cols[e]), Pv[e]
        for side in range(2):
            if side == 1 and r == c:
                break
            rr, cc = (r, c) if side == 0 else (c, r)
            if cc < nx:
                Pt[rr] += v * chi[cc]
                for j in range(cc // 3 * 3 + 3):  # Gamma's row cc: the twists up to its stage
                    PT[rr, j] += v * G[cc, j]
            else:
                PT[rr, cc - nx] += v
    Hc = PT[nx:].copy()
    for i in range(nx):  # Gamma' PT_x: Gamma's column j is zero above stage j // 3
        for j in range(nx):
            g = G[i, j]
            if g != 0.0:
                for m in range(nx):
                    Hc[j, m] += g * PT[i, m]
    for i in range(nx):
        for j in range(i + 1, nx):
            h = 0.5 * (Hc[i, j] + Hc[j, i])
            Hc[i, j] = Hc[j, i] = h
    f = Pt[nx:] + q[nx:]
    gx = Pt[:nx] + q[:nx]
    for i in range(nx):
        for j in range(nx):
            f[j] += G[i, j] * gx[i]
    return Hc, f, G, chi


def daqp_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """``settings`` checked against DAQP's (the keywords of ``daqp.solve``); raises
    :class:`~qpguide.errors.OptionError` for a key DAQP does not have."""
    import inspect

    import daqp

    data = {"H", "f", "A", "bupper", "blower", "sense", "break_points", "is_avi",
            "primal_start", "dual_start"}
    known = sorted(set(inspect.signature(daqp.solve).parameters) - data)
    unknown = sorted(set(settings) - set(known))
    if unknown:
        raise OptionError(f"solver_options: {', '.join(map(repr, unknown))} is not a DAQP "
                          f"setting (solver='daqp'); use any of {', '.join(known)}")
    return dict(settings)


def dynamics_multipliers(A: Array, g_x: Array) -> Array:
    """``nu`` (3H,) solving ``E_x' nu = -g_x`` (module docstring), ``g_x = (P z + q)_x``."""
    H = A.shape[0]
    nu = np.empty(3 * H)
    nu[-3:] = -g_x[-3:]
    for k in range(H - 1, 0, -1):
        nu[3 * k - 3:3 * k] = -g_x[3 * k - 3:3 * k] + A[k].T @ nu[3 * k:3 * k + 3]
    return nu


def condensed_solve(patterns: QPPatterns, Pv: Array, q: Array, Ax: Array, lo: Array,
                    hi: Array, equality: NDArray[np.bool_], A: Array, B: Array,
                    settings: dict[str, Any] | None = None
                    ) -> tuple[Array, Array] | None:
    """The sparse QP of :mod:`.solver` (values on its patterns, bounds, ``equality`` rows,
    the dynamics' Jacobians ``A``, ``B``) solved in its condensed form by DAQP (``settings``:
    :func:`daqp_settings`).

    Returns ``(z, y)``, the multipliers in OSQP's convention (``P z + q + A' y = 0``,
    ``y > 0`` at an upper bound), or ``None`` if DAQP reports no optimum.
    """
    import daqp

    pb = patterns.problem
    H = pb.horizon
    n_eq = patterns.n_eq
    Am = np.zeros(patterns.A_pattern.shape)
    Am[patterns.A_rows, patterns.A_cols] = Ax
    C = Am[n_eq:, 3 * H:]
    Hc, f, G, chi = condensed_qp(A, B, hi[:n_eq], Pv, patterns.P_rows, patterns.P_cols, q)
    lo_c, hi_c = lo[n_eq:], hi[n_eq:]
    bl, bu = solver_bounds(lo_c, hi_c)
    sense = np.where(equality[n_eq:], 5, 0).astype(np.intc)  # 5: an equality (DAQP's flag)
    u, _, flag, info = daqp.solve(Hc, f, C, bu, bl, sense, **(settings or {}))
    if flag not in (1, 2) or not np.all(np.isfinite(u)):
        return None
    u = np.asarray(u, dtype=float)
    x = G @ u + chi
    z = np.concatenate([x, u])
    y = np.zeros(lo.size)
    y[n_eq:] = info["lam"]
    g = patterns.sym_times(Pv, z)[:3 * H] + q[:3 * H]
    y[:n_eq] = dynamics_multipliers(A, g)
    return z, y
