"""The paper's task-priority saturation law, eqs. (31)-(35), one task at a time in
:func:`sigma_step` (shared by the ``sigma`` controller and :func:`priority_saturation`).

Per-wheel limits: each wheel is normalised by its own limit and the law runs with
the bound 1 (for equal limits exactly the paper's law); capacities are fractions of
the limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.errors import NonFiniteInputError, OptionError
from qpguide.util.jit import kernel

__all__ = ["sigma", "sigma_step", "saturation_weights", "priority_saturation",
           "SaturationResult", "IDLE_TASK"]

IDLE_TASK = 1e-12
"""Task norm [fraction of the wheel-speed limit] below which a task counts as idle
(its weight would be set by rounding; ``docs/method.md``, "Weights")."""


def sigma(x: float, c: float) -> float:
    """The saturation function of eq. (31): ``sigma(x, c) = 0`` if ``x = 0``; ``1`` if
    ``0 < |x| < c``; ``c / |x|`` otherwise (capacity ``c >= 0``). Hence ``x sigma(x, c)``
    is ``x`` clipped to ``[-c, c]``."""
    return sigma_step(abs(x), c)[0]


@kernel
def sigma_step(x: float, c: float) -> tuple[float, float, bool]:
    """One task of eqs. (31)-(34): ``(sigma(x, c), c_{h+1}, scaled)``.

    Parameters
    ----------
    x : float
        ``||qdot_h||_inf`` of the task, in units of the wheel-speed limit.
    c : float
        Its capacity ``c_h``.

    Returns
    -------
    weight : float
        ``sigma(x, c)``.
    capacity : float
        ``c_{h+1} = c_h - x sigma(x, c_h)`` of eq. (34); exactly 0 for a scaled
        task (``x >= c``), so no rounding residue lets a lower task through.
    scaled : bool
        Weight < 1 on a non-zero task.
    """
    if x == 0.0:
        return 0.0, c, False
    if x < c:
        return 1.0, c - x, False
    w = c / x
    return w, 0.0, w < 1.0


def saturation_weights(
    norms: Sequence[float], c1: float = 1.0
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Task weights and capacities from the task norms, eqs. (33)-(34).

    Parameters
    ----------
    norms : sequence of float
        ``||qdot_h||_inf`` of each task, highest priority first, in units of
        the wheel-speed limit.
    c1 : float
        Capacity of the first task, ``0 <= c1 <= 1``.

    Returns
    -------
    weights, capacities : tuple of float
        ``sigma(||qdot_h||, c_h)`` and ``c_h`` per task.
    """
    weights = []
    caps = []
    c = c1
    for x in norms:
        caps.append(c)
        w, c, _ = sigma_step(x, c)
        weights.append(w)
    return tuple(weights), tuple(caps)


@dataclass(frozen=True)
class SaturationResult:
    """Output of :func:`priority_saturation`.

    Attributes
    ----------
    qdot : (N,) array
        ``sum_h weights[h] * tasks[h]`` [rad/s], eq. (33).
    weights, capacities : (n,) arrays
        ``sigma(||qdot_h||_inf, c_h)`` and ``c_h`` (fractions of the limit).
    saturated : bool
        Some task was scaled down (weight < 1 on a non-zero task).
    """

    qdot: NDArray[np.float64]
    weights: NDArray[np.float64]
    capacities: NDArray[np.float64]
    saturated: bool


def priority_saturation(
    tasks: Sequence[ArrayLike], qdot_max: float | ArrayLike, c1: float = 1.0
) -> SaturationResult:
    """Combine wheel-speed tasks in strict priority under the wheel limits, eqs. (33)-(34)
    for any number of tasks: ``||qdot_d||_inf <= qdot_max`` always (eq. (35)).

    Parameters
    ----------
    tasks : sequence of (N,) arrays
        Wheel-speed contributions ``qdot_h`` [rad/s], highest priority first.
    qdot_max : float or (N,) array
        Wheel speed limit(s) [rad/s].
    c1 : float
        Capacity of the first task as a fraction of the limit, in ``[0, 1]``.

    Returns
    -------
    SaturationResult
    """
    T = np.atleast_2d(np.asarray(tasks, dtype=float))
    if T.size == 0:
        raise OptionError("priority_saturation: 'tasks' is empty; pass at least one task")
    qmax = np.broadcast_to(np.asarray(qdot_max, dtype=float), T.shape[1:])
    if not np.all(qmax > 0) or not np.all(np.isfinite(qmax)):
        raise OptionError(f"priority_saturation: qdot_max must be finite and > 0 [rad/s], "
                          f"got {qdot_max!r}")
    if not np.all(np.isfinite(T)):
        raise NonFiniteInputError("priority_saturation: tasks contain NaN or inf")
    if not 0.0 <= c1 <= 1.0:
        raise OptionError(f"priority_saturation: c1 must lie in [0, 1], got {c1}")
    scaled = np.abs(T / qmax)
    # A non-zero entry must not underflow to 0 (a subnormal task over a limit > 1): eq. (31)
    # gives weight 0 to the zero task only.
    scaled[(scaled == 0.0) & (T != 0.0)] = np.finfo(float).smallest_subnormal
    norms = np.max(scaled, axis=1)
    w, c = saturation_weights([float(x) for x in norms], c1)
    weights = np.array(w)
    qdot = weights @ T
    saturated = bool(np.any((weights < 1.0) & (norms > 0.0)))
    return SaturationResult(qdot=qdot, weights=weights, capacities=np.array(c), saturated=saturated)
