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

from qpguide.guidance.mpc.discretisation import pose_step_curvature
from qpguide.guidance.mpc.ltv.patterns import QPPatterns

__all__ = ["curvature_values"]

Array = NDArray[np.float64]


def curvature_values(patterns: QPPatterns, starts: Array, ubar: Array, lam: Array) -> Array:
    """Values on ``P``'s pattern of the eigen-clipped dynamics curvature.

    Parameters
    ----------
    patterns : QPPatterns
    starts : (H, 3) array
        Nominal poses at the start of each interval.
    ubar : (H, 3) array
        Nominal twists.
    lam : (H, 3) array
        Multipliers of the dynamics rows ``x_{k+1} - F(x_k, u_k)`` of the previous solve.
    """
    # The Lagrangian term of the rows x_{k+1} - F(x_k, u_k) is -lam' F.
    blocks = -pose_step_curvature(starts, ubar, patterns.problem.intervals, lam)
    blocks[0, 0, :] = blocks[0, :, 0] = 0.0  # phi_0 is data, not a variable
    w, V = np.linalg.eigh(blocks)
    clipped = np.einsum("kij,kj,klj->kil", V, np.maximum(w, 0.0), V)
    result: Array = patterns.curvature_scatter @ clipped.ravel()
    return result
