"""Kinematics of Swedish wheels: the matrix ``M`` of eq. (8) and ``J``.

Conventions (docs/method.md section 1): all vectors are planar and expressed in the
body frame; ``n_h`` is the hub (spin) axis, ``u_gh = R(gamma_h) n_h`` the free
roller rolling direction and ``n_gh = R(90 deg + gamma_h) n_h`` the roller
axis. The body twist is ``xi = [vx, vy, w]`` with ``(vx, vy)`` the velocity of
the reference point in the body frame.

:func:`integrate_pose` moves a pose under a body twist held over a step: the
kinematic plant's step, and the MPC's prediction model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.util.jit import kernel

__all__ = ["wheel_row", "kinematic_matrix", "wheel_jacobian", "rotation", "integrate_pose",
           "twist_map", "twists"]


def rotation(a: float) -> NDArray[np.float64]:
    """Planar rotation matrix ``R(a)`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def wheel_row(
    position: Sequence[float], hub_axis: float, gamma: float
) -> tuple[float, float, float]:
    """Row ``h`` of ``M``, eqs. (5)-(8): ``-[n_gh_x, n_gh_y, b_h . u_gh]``, such that
    ``rho_h cos(gamma_h) qdot_h = row . xi``, for the wheel centre ``b_h`` (``position``,
    body frame [m]), the direction of the hub axis ``n_h`` and the roller angle [rad]."""
    bx, by = float(position[0]), float(position[1])
    a_g = hub_axis + gamma  # direction of u_gh
    ugx, ugy = math.cos(a_g), math.sin(a_g)
    # n_gh = R(90 deg) u_gh
    ngx, ngy = -ugy, ugx
    return (-ngx, -ngy, -(bx * ugx + by * ugy))


def kinematic_matrix(
    positions: Sequence[Sequence[float]], hub_axes: Sequence[float], gammas: Sequence[float]
) -> NDArray[np.float64]:
    """The paper's ``N x 3`` matrix ``M = [Ml | Ma]``, eq. (8)."""
    rows = zip(positions, hub_axes, gammas, strict=True)
    return np.array([wheel_row(b, a, g) for b, a, g in rows])


def wheel_jacobian(M: NDArray[np.float64], radii: Sequence[float], gammas: Sequence[float]
                   ) -> NDArray[np.float64]:
    """``J = diag(1 / (rho_h cos gamma_h)) M`` so that ``qdot = J xi`` (Lemma 1).

    A wheel with ``cos gamma_h = 0`` violates C.1: its row is huge or infinite, and
    the Lemma 1 analysis (:mod:`qpguide.robot.analysis`) reports it.
    """
    scale = np.array([r * math.cos(g) for r, g in zip(radii, gammas, strict=True)])
    with np.errstate(divide="ignore", invalid="ignore"):
        return M / scale[:, None]


@kernel
def integrate_pose(x: float, y: float, phi: float, vx: float, vy: float, w: float,
                   dt: float) -> tuple[float, float, float]:
    """Exact pose after ``dt`` under a constant body twist ``(vx, vy, w)``.

    The body-frame velocity rotates with the chassis, so the inertial
    displacement is ``R(phi) [[sin(w dt), cos(w dt) - 1], [1 - cos(w dt),
    sin(w dt)]] [vx, vy] / w``; for ``|w dt| < 1e-4`` a fourth-order series
    replaces the division (error below 1e-17 relative). Units: pose [m, m, rad], twist
    [m/s, m/s, rad/s], ``dt`` [s].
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


def twist_map(J_pinv: NDArray[np.float64]) -> Callable[[NDArray[np.float64]],
                                                        tuple[float, float, float]]:
    """``qdot -> J^+ qdot`` as a function of plain floats, summed in wheel order.

    ``vx = P[0, 0] q_0 + P[0, 1] q_1 + ...`` left to right, with no fused
    multiply-add (a BLAS product may fuse or reorder), so that :func:`twists`, its
    numpy form over a batch, gives the same bits; generated once per ``J_pinv``
    (3, N), unrolled.
    """
    P = np.asarray(J_pinv, dtype=float)
    key = (P.shape, P.tobytes())
    known = _TWIST_MAPS.get(key)
    if known is not None:
        return known
    n = P.shape[1]
    consts = {f"p{i}_{j}": float(P[i, j]) for i in range(3) for j in range(n)}
    qs = ", ".join(f"q{j}" for j in range(n))
    rows = [" + ".join(f"p{i}_{j} * q{j}" for j in range(n)) for i in range(3)]
    src = (f"def twist(qdot):\n    {qs}{',' if n == 1 else ''} = qdot.tolist()\n"
           f"    return ({rows[0]}, {rows[1]}, {rows[2]})\n")
    scope: dict[str, Any] = dict(consts)
    exec(compile(src, "<qpguide.robot.kinematics.twist_map>", "exec"), scope)  # noqa: S102
    fn: Callable[[NDArray[np.float64]], tuple[float, float, float]] = scope["twist"]
    if len(_TWIST_MAPS) < 256:  # one per robot of a study, generated once
        _TWIST_MAPS[key] = fn
    return fn


_TWIST_MAPS: dict[tuple[tuple[int, ...], bytes], Callable[[NDArray[np.float64]],
                                                          tuple[float, float, float]]] = {}


def twists(J_pinv: NDArray[np.float64], qdot: NDArray[np.float64]) -> NDArray[np.float64]:
    """``J^+ qdot`` (3, B) for each column of ``qdot`` (N, B), summed as :func:`twist_map`
    does."""
    P = np.asarray(J_pinv, dtype=float)
    acc = P[:, 0:1] * qdot[0]
    for j in range(1, P.shape[1]):
        acc = acc + P[:, j:j + 1] * qdot[j]
    return acc
