"""Exact discretisation of the pose kinematics under a body twist held over a step.

The pose ``x = (x, y, phi)`` moves under a constant body twist ``u = (vx, vy, w)``
by (see :func:`qpguide.robot.kinematics.integrate_pose`, the plant's own step)::

    x+ = x + R(phi) [[a, -b], [b, a]] [vx, vy],   phi+ = phi + w h,
    a = sin(w h) / w,   b = (1 - cos(w h)) / w

This module adds what an MPC needs on top of that one numeric step: its
Jacobians ``A = dx+/dx``, ``B = dx+/du`` (for the linear time-varying MPC), its
exact inverse (the twist that moves one pose to another in one step, for the
reference's feed-forward plan) and its CasADi counterpart (for the nonlinear
MPC). The CasADi step uses the same small-angle series as the numeric one, so
the two agree to rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from qpguide.robot.kinematics import integrate_pose

__all__ = ["SERIES_THRESHOLD", "pose_step", "pose_step_jacobians", "pose_step_curvature",
           "twist_between", "pose_step_casadi", "rollout"]

Array = NDArray[np.float64]

SERIES_THRESHOLD = 1e-4
"""``|w h|`` below which the fourth-order series replaces ``sin(w h) / w`` (as in the plant)."""

_JAC_SERIES = 1e-2
"""``|w h|`` below which series replace the derivatives of ``a`` and ``b`` (error < 1e-13)."""


def pose_step(pose: Sequence[float], twist: Sequence[float], h: float
              ) -> tuple[float, float, float]:
    """Pose after ``h`` [s] under the body twist ``twist`` [m/s, m/s, rad/s] (the plant's step)."""
    return integrate_pose(pose[0], pose[1], pose[2], twist[0], twist[1], twist[2], h)


def rollout(pose: Sequence[float], twists: Array, h: Array) -> Array:
    """Poses ``x_1..x_H`` (H, 3) reached from ``pose`` under ``twists`` (H, 3).

    ``h`` (H,) are the step lengths [s].
    """
    out = np.empty((twists.shape[0], 3))
    x, y, phi = float(pose[0]), float(pose[1]), float(pose[2])
    for k, ((vx, vy, w), hk) in enumerate(zip(twists.tolist(), h.tolist(), strict=True)):
        x, y, phi = integrate_pose(x, y, phi, vx, vy, w, hk)
        out[k] = (x, y, phi)
    return out


def _ab(w: Array, h: Array | float) -> tuple[Array, Array, Array, Array]:
    """``a, b`` and their derivatives in ``w``, elementwise, for the steps ``h``."""
    th = w * h
    th2 = th * th
    small = np.abs(th) < SERIES_THRESHOLD
    jsmall = np.abs(th) < _JAC_SERIES
    ws = np.where(small, 1.0, w)
    wj = np.where(jsmall, 1.0, w)
    a = np.where(small, h * (1.0 - th2 / 6.0 + th2 * th2 / 120.0), np.sin(th) / ws)
    b = np.where(small, h * th * (0.5 - th2 / 24.0), (1.0 - np.cos(th)) / ws)
    da = np.where(jsmall, h * h * th * (-1.0 / 3.0 + th2 / 30.0 - th2 * th2 / 840.0),
                  (th * np.cos(th) - np.sin(th)) / (wj * wj))
    db = np.where(jsmall, h * h * (0.5 - th2 / 8.0 + th2 * th2 / 144.0),
                  (th * np.sin(th) - 1.0 + np.cos(th)) / (wj * wj))
    return a, b, da, db


def pose_step_jacobians(poses: Array, twists: Array, h: Array | float
                        ) -> tuple[Array, Array]:
    """Jacobians of the exact step at ``K`` points, vectorised.

    Parameters
    ----------
    poses : (K, 3) array
        Poses ``x_k`` [m, m, rad].
    twists : (K, 3) array
        Body twists ``u_k`` [m/s, m/s, rad/s].
    h : float or (K,) array
        Step lengths [s].

    Returns
    -------
    A, B : (K, 3, 3) arrays
        ``dx_{k+1}/dx_k`` and ``dx_{k+1}/du_k``.
    """
    phi = poses[:, 2]
    vx, vy, w = twists[:, 0], twists[:, 1], twists[:, 2]
    a, b, da, db = _ab(w, h)
    c, s = np.cos(phi), np.sin(phi)
    dxb = a * vx - b * vy
    dyb = b * vx + a * vy
    K = poses.shape[0]
    A = np.zeros((K, 3, 3))
    A[:, 0, 0] = A[:, 1, 1] = A[:, 2, 2] = 1.0
    A[:, 0, 2] = -s * dxb - c * dyb
    A[:, 1, 2] = c * dxb - s * dyb
    B = np.zeros((K, 3, 3))
    # d(dxb, dyb)/d(vx, vy) = [[a, -b], [b, a]], rotated by R(phi).
    B[:, 0, 0] = c * a - s * b
    B[:, 1, 0] = s * a + c * b
    B[:, 0, 1] = -c * b - s * a
    B[:, 1, 1] = -s * b + c * a
    ddx = da * vx - db * vy
    ddy = db * vx + da * vy
    B[:, 0, 2] = c * ddx - s * ddy
    B[:, 1, 2] = s * ddx + c * ddy
    B[:, 2, 2] = h
    return A, B


def _ab2(w: Array, h: Array | float) -> tuple[Array, Array]:
    """Second derivatives of ``a`` and ``b`` in ``w``, elementwise."""
    th = w * h
    th2 = th * th
    jsmall = np.abs(th) < _JAC_SERIES
    wj = np.where(jsmall, 1.0, w)
    s, c = np.sin(th), np.cos(th)
    h3 = h * h * h
    dda = np.where(jsmall, h3 * (-1.0 / 3.0 + th2 / 10.0 - th2 * th2 / 168.0),
                   (2.0 * s - 2.0 * th * c - th2 * s) / (wj * wj * wj))
    ddb = np.where(jsmall, h3 * th * (-0.25 + th2 / 36.0 - th2 * th2 / 960.0),
                   (th2 * c - 2.0 * th * s + 2.0 - 2.0 * c) / (wj * wj * wj))
    return dda, ddb


def pose_step_curvature(poses: Array, twists: Array, h: Array | float, lam: Array) -> Array:
    """Hessian of ``lam' F(x, u)`` in ``(phi, vx, vy, w)`` at ``K`` points, vectorised.

    ``F`` is the exact step; only the position rows are curved. With
    ``(p1, p2) = R(phi)' (lam_x, lam_y)`` and the body displacement
    ``d = [[a, -b], [b, a]] [vx, vy]``, ``lam' F = p' d`` plus terms linear in
    the variables, so the second derivatives follow from ``a, b`` and their
    derivatives in ``w``.

    Parameters
    ----------
    poses, twists : (K, 3) arrays
    h : float or (K,) array
        Step lengths [s].
    lam : (K, 3) array
        Multipliers of the rows ``x_{k+1} - F(x_k, u_k)``'s three components.

    Returns
    -------
    (K, 4, 4) array
    """
    phi = poses[:, 2]
    vx, vy, w = twists[:, 0], twists[:, 1], twists[:, 2]
    a, b, da, db = _ab(w, h)
    dda, ddb = _ab2(w, h)
    c, s = np.cos(phi), np.sin(phi)
    p1 = c * lam[:, 0] + s * lam[:, 1]
    p2 = -s * lam[:, 0] + c * lam[:, 1]
    dxb, dyb = a * vx - b * vy, b * vx + a * vy
    dxw, dyw = da * vx - db * vy, db * vx + da * vy
    dxww, dyww = dda * vx - ddb * vy, ddb * vx + dda * vy
    K = poses.shape[0]
    Hs = np.zeros((K, 4, 4))
    Hs[:, 0, 0] = -(p1 * dxb + p2 * dyb)
    Hs[:, 0, 1] = Hs[:, 1, 0] = p2 * a - p1 * b
    Hs[:, 0, 2] = Hs[:, 2, 0] = -p2 * b - p1 * a
    Hs[:, 0, 3] = Hs[:, 3, 0] = p2 * dxw - p1 * dyw
    Hs[:, 1, 3] = Hs[:, 3, 1] = p1 * da + p2 * db
    Hs[:, 2, 3] = Hs[:, 3, 2] = -p1 * db + p2 * da
    Hs[:, 3, 3] = p1 * dxww + p2 * dyww
    return Hs


def twist_between(poses: Array, h: Array | float) -> Array:
    """The twists that move ``poses[k]`` to ``poses[k + 1]`` in one step ``h`` exactly.

    The exact inverse of :func:`pose_step`: ``w = dphi / h`` and the body
    displacement ``R(phi)' dr`` solved through ``[[a, -b], [b, a]]``
    (invertible for ``|w h| < 2 pi``).

    Parameters
    ----------
    poses : (K+1, 3) array
        Poses, ``phi`` not wrapped [m, m, rad].
    h : float or (K,) array
        Step lengths [s].

    Returns
    -------
    (K, 3) array
        Body twists [m/s, m/s, rad/s].
    """
    d = np.diff(poses, axis=0)
    phi = poses[:-1, 2]
    w = d[:, 2] / h
    a, b, _, _ = _ab(w, h)
    c, s = np.cos(phi), np.sin(phi)
    dxb = c * d[:, 0] + s * d[:, 1]
    dyb = -s * d[:, 0] + c * d[:, 1]
    det = a * a + b * b
    return np.column_stack([(a * dxb + b * dyb) / det, (a * dyb - b * dxb) / det, w])


def pose_step_casadi(pose: Any, twist: Any, h: Any) -> Any:
    """CasADi expression of the exact step, equal to :func:`pose_step` to rounding.

    Parameters
    ----------
    pose, twist : casadi.SX or casadi.MX (3, 1)
        Pose [m, m, rad] and body twist [m/s, m/s, rad/s].
    h : float or casadi scalar
        Step [s].

    Returns
    -------
    casadi expression (3, 1)
        The next pose.

    Notes
    -----
    Both branches of the small-angle switch are evaluated by CasADi, so the
    exact branch divides by a ``w`` moved away from zero; the switch then
    selects the series, whose derivatives are exact at ``w = 0``.
    """
    w = twist[2]
    th = w * h
    th2 = th * th
    small = ca.fabs(th) < SERIES_THRESHOLD
    ws = ca.if_else(small, 1.0, w)
    a = ca.if_else(small, h * (1.0 - th2 / 6.0 + th2 * th2 / 120.0), ca.sin(th) / ws)
    b = ca.if_else(small, h * th * (0.5 - th2 / 24.0), (1.0 - ca.cos(th)) / ws)
    dxb = a * twist[0] - b * twist[1]
    dyb = b * twist[0] + a * twist[1]
    c, s = ca.cos(pose[2]), ca.sin(pose[2])
    return ca.vertcat(pose[0] + c * dxb - s * dyb, pose[1] + s * dxb + c * dyb, pose[2] + th)
