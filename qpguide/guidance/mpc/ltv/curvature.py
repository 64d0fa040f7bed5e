"""The dynamics' curvature in the LTV MPC's cost: one convexified SQP step.

The plain linearisation's optimiser exploits ``dx+/dw``, whose sign flips with ``w`` (the
yaw rate chatters by 1.2 rad/s on the paper start); the cost therefore includes ``1/2 (z -
zbar)' C (z - zbar)``, ``C`` the Hessian of ``-lambda' F`` on ``(phi_k, u_k)`` for the previous
solve's multipliers, eigen-clipped per block (the flips drop to 0.2 rad/s).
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
    """The eigen-clipped curvature ``C`` on ``P``'s pattern (upper triangle), and ``C zbar``.

    ``lin``: the nominal trajectory; ``lam`` (H, 3): the multipliers of the
    dynamics rows ``x_{k+1} - F(x_k, u_k)`` of the previous solve;
    ``z_nominal``: ``zbar``.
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
