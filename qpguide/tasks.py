"""The two tasks of trajectory tracking, shared by every controller (:func:`task_terms`).

Position task (eq. (23)): desired velocity ``rdot_d + Kr e_r``, ``e_r = r_d - r``.
Heading task (eq. (24)): desired yaw rate ``phidot_d + Kphi e_phi``, ``e_phi =
phi_d - phi`` wrapped to ``(-pi, pi]``. Each is split into a feed-forward and a
feedback term, which the paper's law prioritises separately (eqs. (38)-(41)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import OptionError
from qpguide.util.jit import kernel

__all__ = ["wrap_angle", "wrap_angles", "task_terms", "PositionTask", "HeadingTask",
           "position_gain"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@kernel
def wrap_angle(a: float) -> float:
    """Wrap an angle to ``(-pi, pi]`` [rad] (``fmod`` is called only where it is not the
    identity, ``|a + pi| >= 2 pi``)."""
    w = a + _PI
    if not -_TWO_PI < w < _TWO_PI:
        w = float(np.fmod(w, _TWO_PI))
    if w <= 0.0:
        w += _TWO_PI
    return w - _PI


@kernel
def task_terms(x: float, y: float, phi: float, r_x: float, r_y: float, rdot_x: float,
               rdot_y: float, phi_d: float, phidot_d: float, k11: float, k12: float,
               k22: float, kphi: float
               ) -> tuple[float, float, float, float, float, float, float, float, float,
                          float, float]:
    """The errors of eqs. (23)-(24) and the four tasks as body-frame twist components.

    Parameters
    ----------
    x, y, phi : float
        The pose [m, m, rad].
    r_x, r_y, rdot_x, rdot_y, phi_d, phidot_d : float
        The reference sample ``r_d`` [m], ``rdot_d`` [m/s], ``phi_d`` [rad],
        ``phidot_d`` [rad/s].
    k11, k12, k22, kphi : float
        The symmetric ``Kr`` and ``Kphi`` [1/s].

    Returns
    -------
    (ex, ey, e_phi, cos_phi, sin_phi, pff_x, pff_y, pfb_x, pfb_y, wff, wfb)
        ``e_r`` [m] (inertial), ``e_phi`` [rad], the rotation used, body-frame
        ``R' rdot_d`` and ``R' Kr e_r`` [m/s], ``phidot_d`` and ``Kphi e_phi`` [rad/s].
    """
    c = math.cos(phi)
    s = math.sin(phi)
    ex = r_x - x
    ey = r_y - y
    e_phi = wrap_angle(phi_d - phi)
    fx = k11 * ex + k12 * ey
    fy = k12 * ex + k22 * ey
    return (ex, ey, e_phi, c, s, c * rdot_x + s * rdot_y, c * rdot_y - s * rdot_x,
            c * fx + s * fy, c * fy - s * fx, phidot_d, kphi * e_phi)


def wrap_angles(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`wrap_angle` of every entry of an array, by the same ``fmod`` steps."""
    w = np.fmod(a + math.pi, _TWO_PI)
    w = np.where(w <= 0.0, w + _TWO_PI, w)
    return w - math.pi


def position_gain(kr: float | ArrayLike) -> tuple[float, float, float]:
    """Validate ``Kr`` (scalar > 0 or 2x2 symmetric positive definite) as ``(k11, k12, k22)``."""
    if isinstance(kr, bool):
        raise OptionError(f"kr: must be a number or a 2x2 matrix [1/s], got {kr!r}")
    try:
        K = np.asarray(kr, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"kr: must be a number or a 2x2 matrix [1/s], got {kr!r}") from None
    if K.ndim == 0:
        k = float(K)
        if not (math.isfinite(k) and k > 0):
            raise OptionError(f"kr: a scalar gain must be finite and > 0 [1/s], got {kr!r}")
        return (k, 0.0, k)
    if K.shape != (2, 2) or not np.all(np.isfinite(K)):
        raise OptionError(f"kr: must be a scalar or a finite 2x2 matrix [1/s], got {kr!r}")
    if abs(K[0, 1] - K[1, 0]) > 1e-12 * max(1.0, float(np.abs(K).max())):
        raise OptionError(f"kr: a matrix gain must be symmetric, got {K.tolist()}")
    if np.linalg.eigvalsh(K).min() <= 0:
        raise OptionError(f"kr: a matrix gain must be positive definite, got {K.tolist()}")
    return (float(K[0, 0]), float(K[0, 1]), float(K[1, 1]))


@dataclass(frozen=True)
class PositionTask:
    """The position task, eq. (23), with gain ``kr = (k11, k12, k22)`` [1/s] (its terms:
    :func:`task_terms`)."""

    kr: tuple[float, float, float]

    @classmethod
    def with_gain(cls, kr: float | ArrayLike) -> PositionTask:
        """The task with gain ``kr`` (validated by :func:`position_gain`)."""
        return cls(position_gain(kr))

    @property
    def matrix(self) -> list[list[float]]:
        """``Kr`` as a 2x2 nested list [1/s] (JSON-able; rebuilds the task)."""
        k11, k12, k22 = self.kr
        return [[k11, k12], [k12, k22]]


@dataclass(frozen=True)
class HeadingTask:
    """The heading task, eq. (24), with gain ``kphi > 0`` [1/s] (its terms:
    :func:`task_terms`)."""

    kphi: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "kphi", validate.positive("kphi", self.kphi, "1/s"))
