"""The kinematic plant: the pose under a body twist held constant over a step."""

from __future__ import annotations

import math

__all__ = ["integrate_pose"]


def integrate_pose(x: float, y: float, phi: float, vx: float, vy: float, w: float,
                   dt: float) -> tuple[float, float, float]:
    """Exact pose after ``dt`` under a constant body twist ``(vx, vy, w)``.

    The body-frame velocity rotates with the chassis, so the inertial
    displacement is ``R(phi) [[sin(w dt), cos(w dt) - 1], [1 - cos(w dt),
    sin(w dt)]] [vx, vy] / w``; for ``|w dt| < 1e-4`` a fourth-order series
    replaces the division (error below 1e-17 relative).

    Parameters
    ----------
    x, y, phi : float
        Pose [m, m, rad].
    vx, vy, w : float
        Body twist [m/s, m/s, rad/s].
    dt : float
        Step [s].
    """
    th = w * dt
    if abs(th) < 1e-4:
        th2 = th * th
        a = dt * (1.0 - th2 / 6.0 + th2 * th2 / 120.0)  # sin(th) / w
        b = dt * th * (0.5 - th2 / 24.0)  # (1 - cos(th)) / w
    else:
        a = math.sin(th) / w
        b = (1.0 - math.cos(th)) / w
    dxb = a * vx - b * vy
    dyb = b * vx + a * vy
    c, s = math.cos(phi), math.sin(phi)
    return x + c * dxb - s * dyb, y + s * dxb + c * dyb, phi + th
