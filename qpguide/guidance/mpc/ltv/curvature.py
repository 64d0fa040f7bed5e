"""The dynamics' curvature in the LTV MPC's cost: one convexified SQP step.

With weights 1000 : 1 the optimiser of the plain linearisation exploits the
linear model's ``dx+/dw``, whose sign flips with ``w`` (``sin(w h)/w`` is
even in ``w``): the curvature the linearisation drops decides the
low-priority input, and the yaw rate chatters by 1.2 rad/s between steps on
the paper start. The cost therefore includes ``1/2 (z - zbar)' C (z - zbar)``
with ``C`` the Hessian of ``-lambda' F`` on ``(phi_k, u_k)``, ``lambda`` the
dynamics multipliers of the previous solve, eigen-clipped per block to be
positive semi-definite (measured: the flips drop to 0.2 rad/s, as with the
nonlinear MPC's 0.15 rad/s).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.mpc.discretisation import Linearisation, symmetric_blocks
from qpguide.guidance.mpc.ltv.patterns import QPPatterns

__all__ = ["curvature_values"]

Array = NDArray[np.float64]

def curvature_values(patterns: QPPatterns, lin: Linearisation, lam: Array, z_nominal: Array
                     ) -> tuple[Array, Array]:
    """Values on ``P``'s pattern of the eigen-clipped dynamics curvature ``C``, and ``C zbar``.

    Parameters
    ----------
    patterns : QPPatterns
    lin : Linearisation
        The nominal trajectory (:func:`~qpguide.guidance.mpc.discretisation.linearise`).
    lam : (H, 3) array
        Multipliers of the dynamics rows ``x_{k+1} - F(x_k, u_k)`` of the previous solve.
    z_nominal : (6 H,) array
        The nominal ``zbar`` (the curvature term is ``1/2 (z - zbar)' C (z - zbar)``).

    Returns
    -------
    values : (nnz(P),) array
        ``C`` on ``P``'s pattern (upper triangle).
    c_zbar : (6 H,) array
        ``C zbar``.
    """
    # The Lagrangian term of the rows x_{k+1} - F(x_k, u_k) is -lam' F.
    blocks = symmetric_blocks(-lin.curvature_entries(lam))
    blocks[0, 0, :] = blocks[0, :, 0] = 0.0  # phi_0 is data, not a variable
    w, V = np.linalg.eigh(blocks)
    clipped = np.einsum("kij,kj,klj->kil", V, np.maximum(w, 0.0), V)
    clipped[0, 0, :] = clipped[0, :, 0] = 0.0  # (rounding): no entry of P there
    values = np.zeros(patterns.P_rows.size)
    values[patterns.curvature_slots] = clipped.reshape(-1)[patterns.curvature_take]
    idx = patterns.curvature_index  # (H, 4): phi_k (0 for k = 0, unused), u_k
    c_zbar = np.zeros(z_nominal.size)
    prod = np.einsum("kij,kj->ki", clipped, z_nominal[idx])
    c_zbar[idx[:, 1:]] = prod[:, 1:]
    c_zbar[idx[1:, 0]] = prod[1:, 0]
    return values, c_zbar
