"""The bench's reference for ``sigma``: eqs. (31)-(34) transcribed plainly in Python.

The comparison target of ``qpguide bench guidance``, held to
:class:`~qpguide.guidance.sigma_law.SigmaGuidance` by ``tests/test_bench_sigma_plain.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.references import Reference
from qpguide.robot.model import Robot

__all__ = ["PlainSigma"]


class PlainSigma:
    """``qdot_d = sum_h qdot_h sigma(||qdot_h||_inf, c_h)`` in plain Python floats, with
    ``kr`` the ``Kr`` of eq. (23) and ``kphi`` the ``Kphi`` of eq. (24) [1/s]."""

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0) -> None:
        K = np.asarray(kr, dtype=float) * (np.eye(2) if np.ndim(kr) == 0 else 1.0)
        self.k11, self.k12, self.k22 = float(K[0, 0]), float(K[0, 1]), float(K[1, 1])
        self.kphi = float(kphi)
        self.position_first = priority == "position"
        self.J = [(float(a), float(b), float(c)) for a, b, c in robot.J]
        self.qmax = [float(q) for q in robot.qdot_max]

    def norm(self, vx: float, vy: float, w: float) -> float:
        """``||J [vx, vy, w]||_inf`` in units of each wheel's limit."""
        return max(abs(a * vx + b * vy + c * w) / m
                   for (a, b, c), m in zip(self.J, self.qmax, strict=True))

    def command(self, t: float, pose: Sequence[float], reference: Reference
                ) -> NDArray[np.float64]:
        """The wheel speeds of eqs. (31)-(34) at ``(t, pose)``."""
        s = reference(t)
        x, y, phi = pose
        c, sn = math.cos(phi), math.sin(phi)
        # Errors of eqs. (23)-(24), the heading error wrapped to (-pi, pi].
        ex, ey = s.r[0] - x, s.r[1] - y
        w = math.fmod(s.phi - phi + math.pi, 2.0 * math.pi)
        e_phi = (w + 2.0 * math.pi if w <= 0.0 else w) - math.pi
        fx = self.k11 * ex + self.k12 * ey
        fy = self.k12 * ex + self.k22 * ey
        # The four tasks as body twists, eqs. (38)-(41); (47)-(50) reorder them.
        position = [(c * s.rdot[0] + sn * s.rdot[1], c * s.rdot[1] - sn * s.rdot[0], 0.0),
                    (c * fx + sn * fy, c * fy - sn * fx, 0.0)]
        heading = [(0.0, 0.0, s.phidot), (0.0, 0.0, self.kphi * e_phi)]
        tasks = position + heading if self.position_first else heading + position
        # eqs. (31)-(34): each task scaled into the capacity the higher ones left.
        cap = 1.0
        vx = vy = w = 0.0
        for tx, ty, tw in tasks:
            n = self.norm(tx, ty, tw)
            if n == 0.0:
                continue
            f = 1.0 if n < cap else cap / n
            cap = cap - n if n < cap else 0.0
            vx, vy, w = vx + f * tx, vy + f * ty, w + f * tw
        q = [a * vx + b * vy + cc * w for a, b, cc in self.J]
        return np.array([min(max(v, -m), m) for v, m in zip(q, self.qmax, strict=True)])
