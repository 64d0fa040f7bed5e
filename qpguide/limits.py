"""Wheel limits as linear inequalities on the body twist, shared by QP and MPC.

Each limit returns ``(G, h)`` with ``G xi <= h``; the closed-form laws enforce
the same wheel-speed limit through the saturation law instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WheelSpeedLimit", "WheelAccelerationLimit", "project_to_bound"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WheelSpeedLimit:
    """``|J xi|_j <= qdot_max_j`` for every wheel.

    Attributes
    ----------
    qdot_max : (N,) array
        Wheel speed limits [rad/s].
    """

    qdot_max: Array

    def qp_inequalities(self, J: Array) -> tuple[Array, Array]:
        """``G = [J; -J]``, ``h = [qdot_max; qdot_max]``."""
        return np.vstack([J, -J]), np.concatenate([self.qdot_max, self.qdot_max])

    def box(self) -> tuple[Array, Array]:
        """``l <= J xi <= u`` form (OSQP): ``(-qdot_max, qdot_max)``."""
        return -self.qdot_max, self.qdot_max


@dataclass(frozen=True)
class WheelAccelerationLimit:
    """``|qdot - qdot_prev|_j <= a_max_j dt``.

    Attributes
    ----------
    a_max : (N,) array
        Wheel acceleration limits [rad/s^2].
    dt : float
        Step over which the change is taken [s].
    """

    a_max: Array
    dt: float

    def box(self, qdot_prev: ArrayLike) -> tuple[Array, Array]:
        """``l <= J xi <= u`` form: ``qdot_prev -+ a_max dt``."""
        q = np.asarray(qdot_prev, dtype=float)
        d = self.a_max * self.dt
        return q - d, q + d

    def qp_inequalities(self, J: Array, qdot_prev: ArrayLike) -> tuple[Array, Array]:
        lo, hi = self.box(qdot_prev)
        return np.vstack([J, -J]), np.concatenate([hi, -lo])


def project_to_bound(qdot: Array, qdot_max: Array) -> Array:
    """Scale ``qdot`` uniformly so that ``|qdot_j| <= qdot_max_j`` holds exactly.

    Used on solver outputs, which meet the bound only to solver tolerance.
    Scaling (rather than clipping) keeps ``qdot`` in ``range(J)``.
    """
    if np.all(np.abs(qdot) <= qdot_max):
        return qdot
    load = float(np.max(np.abs(qdot) / qdot_max))
    out = qdot / load if load > 1.0 else qdot
    # The ratio and the division can each round one ulp the wrong way; clip that ulp away.
    return np.clip(out, -qdot_max, qdot_max)
