"""Exact discretisation of the pose kinematics under a body twist held over a step.

The plant's step (:func:`qpguide.robot.kinematics.integrate_pose`), ``x+ = x + R(phi)
[[a, -b], [b, a]] [vx, vy]``, ``phi+ = phi + w h``, ``a = sin(w h) / w``, ``b = (1 - cos(w
h)) / w``, and what an MPC needs of it: its Jacobians and curvature (LTV MPC), its exact
inverse (the feed-forward plan) and its CasADi counterpart (nonlinear MPC, equal to rounding).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from qpguide.robot.kinematics import integrate_pose

__all__ = ["SERIES_THRESHOLD", "JACOBIAN_SERIES_THRESHOLD", "pose_step_jacobians",
           "pose_step_curvature", "symmetric_blocks", "twist_between", "pose_step_casadi",
           "rollout", "Linearisation", "linearise"]

Array = NDArray[np.float64]

SERIES_THRESHOLD = 1e-4
"""``|w h|`` below which the fourth-order series replaces ``sin(w h) / w`` (as in the plant)."""

JACOBIAN_SERIES_THRESHOLD = 1e-2
"""``|w h|`` below which series replace the derivatives of ``a`` and ``b`` (error < 1e-13)."""


def rollout(pose: Sequence[float], twists: Array, h: Array) -> Array:
    """Poses ``x_1..x_H`` (H, 3) reached from ``pose`` under ``twists`` (H, 3) over ``h`` [s]."""
    out = np.empty((twists.shape[0], 3))
    x, y, phi = float(pose[0]), float(pose[1]), float(pose[2])
    for k, ((vx, vy, w), hk) in enumerate(zip(twists.tolist(), h.tolist(), strict=True)):
        x, y, phi = integrate_pose(x, y, phi, vx, vy, w, hk)
        out[k] = (x, y, phi)
    return out


def _ab_terms(w: Array, h: Array | float, order: int
              ) -> tuple[Array, Array, Array | None, Array | None, Array | None, Array | None]:
    """``a, b`` and their first (``order >= 1``) and second (``order >= 2``) derivatives in ``w``:
    series below the thresholds, closed forms above (a branch no element takes is skipped)."""
    th = w * h
    th2 = th * th
    ath = np.abs(th)
    trig: list[Array] = []

    def sin_cos() -> tuple[Array, Array]:
        if not trig:
            trig.extend((np.sin(th), np.cos(th)))
        return trig[0], trig[1]

    def pick(mask: NDArray[np.bool_], series: Any, direct: Any) -> Array:
        taken = np.count_nonzero(mask)
        if taken == mask.size:
            out: Array = series()
            return out
        if taken == 0:
            out = direct(w)
            return out
        out = np.where(mask, series(), direct(np.where(mask, 1.0, w)))
        return out

    small = ath < SERIES_THRESHOLD
    a = pick(small, lambda: h * (1.0 - th2 / 6.0 + th2 * th2 / 120.0),
             lambda ws: sin_cos()[0] / ws)
    b = pick(small, lambda: h * th * (0.5 - th2 / 24.0), lambda ws: (1.0 - sin_cos()[1]) / ws)
    if order < 1:
        return a, b, None, None, None, None
    jsmall = ath < JACOBIAN_SERIES_THRESHOLD
    da = pick(jsmall, lambda: h * h * th * (-1.0 / 3.0 + th2 / 30.0 - th2 * th2 / 840.0),
              lambda wj: (th * sin_cos()[1] - sin_cos()[0]) / (wj * wj))
    db = pick(jsmall, lambda: h * h * (0.5 - th2 / 8.0 + th2 * th2 / 144.0),
              lambda wj: (th * sin_cos()[0] - 1.0 + sin_cos()[1]) / (wj * wj))
    if order < 2:
        return a, b, da, db, None, None
    h3 = h * h * h
    dda = pick(jsmall, lambda: h3 * (-1.0 / 3.0 + th2 / 10.0 - th2 * th2 / 168.0),
               lambda wj: (2.0 * sin_cos()[0] - 2.0 * th * sin_cos()[1] - th2 * sin_cos()[0])
               / (wj * wj * wj))
    ddb = pick(jsmall, lambda: h3 * th * (-0.25 + th2 / 36.0 - th2 * th2 / 960.0),
               lambda wj: (th2 * sin_cos()[1] - 2.0 * th * sin_cos()[0] + 2.0
                           - 2.0 * sin_cos()[1]) / (wj * wj * wj))
    return a, b, da, db, dda, ddb


def _step_terms(phi: Array, twists: Array, h: Array | float, curvature: bool
                ) -> tuple[Array, ...]:
    """``c, s, a, b, da, db, dxb, dyb, dxw, dyw`` of the step at ``(phi, twists)``, and with
    ``curvature`` ``dxww, dyww``: ``(dxb, dyb)`` is the body displacement, ``w`` subscripts
    its derivatives in ``w``."""
    vx, vy, w = twists[:, 0], twists[:, 1], twists[:, 2]
    a, b, da, db, dda, ddb = _ab_terms(w, h, 2 if curvature else 1)
    assert da is not None and db is not None
    c, s = np.cos(phi), np.sin(phi)
    terms = (c, s, a, b, da, db, a * vx - b * vy, b * vx + a * vy, da * vx - db * vy,
             db * vx + da * vy)
    if not curvature:
        return terms
    assert dda is not None and ddb is not None
    return terms + (dda * vx - ddb * vy, ddb * vx + dda * vy)


def _jacobians(terms: tuple[Array, ...], h: Array | float) -> tuple[Array, Array]:
    """``A = dx_{k+1}/dx_k`` and ``B = dx_{k+1}/du_k`` (K, 3, 3) from :func:`_step_terms`."""
    c, s, a, b, _, _, dxb, dyb, dxw, dyw = terms[:10]
    K = a.shape[0]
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
    B[:, 0, 2] = c * dxw - s * dyw
    B[:, 1, 2] = s * dxw + c * dyw
    B[:, 2, 2] = h
    return A, B


def pose_step_jacobians(poses: Array, twists: Array, h: Array | float
                        ) -> tuple[Array, Array]:
    """Jacobians ``A = dx_{k+1}/dx_k``, ``B = dx_{k+1}/du_k`` (K, 3, 3) of the exact step at
    the poses (K, 3) [m, m, rad] and body twists (K, 3) [m/s, m/s, rad/s], steps ``h`` [s]."""
    return _jacobians(_step_terms(poses[:, 2], twists, h, False), h)


_ENTRIES = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 3), (2, 3), (3, 3))
"""The distinct entries of a curvature block (:meth:`Linearisation.curvature_entries`)."""
_FLAT = np.array([4 * i + j for i, j in _ENTRIES])
_MIRROR = np.array([4 * j + i for i, j in _ENTRIES])


def symmetric_blocks(entries: Array) -> Array:
    """The symmetric (K, 4, 4) blocks of the seven distinct entries (7, K) (the others 0)."""
    flat = np.zeros((entries.shape[1], 16))
    flat[:, _FLAT] = entries.T
    flat[:, _MIRROR] = entries.T
    return flat.reshape(-1, 4, 4)


def _curvature_entries(terms: tuple[Array, ...], lam: Array) -> Array:
    """:meth:`Linearisation.curvature_entries` from :func:`_step_terms`."""
    c, s, a, b, da, db, dxb, dyb, dxw, dyw, dxww, dyww = terms
    l0, l1 = lam[:, 0], lam[:, 1]
    p1 = c * l0 + s * l1
    p2 = -s * l0 + c * l1
    out = np.empty((7, c.size))
    out[0] = -(p1 * dxb + p2 * dyb)
    out[1] = p2 * a - p1 * b
    out[2] = -p2 * b - p1 * a
    out[3] = p2 * dxw - p1 * dyw
    out[4] = p1 * da + p2 * db
    out[5] = -p1 * db + p2 * da
    out[6] = p1 * dxww + p2 * dyww
    return out


def pose_step_curvature(poses: Array, twists: Array, h: Array | float, lam: Array) -> Array:
    """Hessian (K, 4, 4) of ``lam' F(x, u)`` in ``(phi, vx, vy, w)`` at ``poses``, ``twists``
    (K, 3), steps ``h`` [s], for the multipliers ``lam`` (K, 3) of ``x_{k+1} - F(x_k, u_k)``.

    ``F`` is the exact step: with ``(p1, p2) = R(phi)' (lam_x, lam_y)`` and the
    body displacement ``d``, ``lam' F = p' d`` plus terms linear in the variables.
    """
    return symmetric_blocks(_curvature_entries(_step_terms(poses[:, 2], twists, h, True), lam))


@dataclass(frozen=True)
class Linearisation:
    """A nominal trajectory (``poses`` ``xbar_1..xbar_K``, ``starts`` ``xbar_0..xbar_{K-1}``) and
    the exact step's Jacobians ``A``, ``B`` along it (:func:`linearise`)."""

    poses: Array
    starts: Array
    A: Array
    B: Array
    _terms: tuple[Array, ...] | None = None

    def curvature_entries(self, lam: Array) -> Array:
        """The seven distinct entries (7, K) of :func:`pose_step_curvature` for ``lam`` (K, 3).

        In the order ``(0,0), (0,1), (0,2), (0,3), (1,3), (2,3), (3,3)``; the
        others are zero or their mirror.
        """
        if self._terms is None:
            raise ValueError("linearise(..., curvature=False) keeps no curvature terms")
        return _curvature_entries(self._terms, lam)


def linearise(pose: Sequence[float], twists: Array, h: Array, curvature: bool = True
              ) -> Linearisation:
    """The nominal trajectory of ``twists`` (K, 3) over ``h`` (K,) [s] from ``pose`` and its
    Jacobians, vectorised (``curvature``: keep what :meth:`Linearisation.curvature_entries`
    needs).

    The poses equal :func:`rollout`'s to rounding (the headings exactly).
    """
    K = twists.shape[0]
    # The trajectory: each column the running sum of its increments from the start pose.
    traj = np.empty((K + 1, 3))
    traj[0] = pose[0], pose[1], pose[2]
    traj[1:, 2] = twists[:, 2] * h
    np.add.accumulate(traj[:, 2], out=traj[:, 2])
    terms = _step_terms(traj[:-1, 2], twists, h, curvature)
    c, s, dxb, dyb = terms[0], terms[1], terms[6], terms[7]
    traj[1:, 0] = c * dxb - s * dyb
    traj[1:, 1] = s * dxb + c * dyb
    np.add.accumulate(traj[:, :2], axis=0, out=traj[:, :2])
    A, B = _jacobians(terms, h)
    return Linearisation(traj[1:], traj[:-1], A, B, terms if curvature else None)


def twist_between(poses: Array, h: Array | float) -> Array:
    """The twists (K, 3) [m/s, m/s, rad/s] that move ``poses[k]`` to ``poses[k + 1]`` in one
    step ``h`` [s] exactly.

    The exact inverse of the plant's step (module docstring): ``w = dphi / h`` and ``R(phi)' dr``
    solved through ``[[a, -b], [b, a]]`` (invertible for ``|w h| < 2 pi``);
    ``poses`` (K+1, 3) [m, m, rad], ``phi`` not wrapped.
    """
    d = poses[1:] - poses[:-1]
    phi = poses[:-1, 2]
    w = d[:, 2] / h
    a, b, _, _, _, _ = _ab_terms(w, h, 0)
    c, s = np.cos(phi), np.sin(phi)
    dxb = c * d[:, 0] + s * d[:, 1]
    dyb = -s * d[:, 0] + c * d[:, 1]
    det = a * a + b * b
    out = np.empty((w.size, 3))
    out[:, 0] = (a * dxb + b * dyb) / det
    out[:, 1] = (a * dyb - b * dxb) / det
    out[:, 2] = w
    return out


def pose_step_casadi(pose: Any, twist: Any, h: Any) -> Any:
    """The next pose (CasADi (3, 1)) after ``h`` [s] from ``pose`` under ``twist`` (SX or MX
    (3, 1)), equal to the plant's step to rounding.

    CasADi evaluates both branches of the small-angle switch, so the exact one
    divides by a ``w`` moved away from zero.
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
