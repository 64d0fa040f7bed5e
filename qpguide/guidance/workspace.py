"""The arrays a closed-form law's per-run arithmetic reads and writes, and its shared steps.

Every closed-form law has one per-run :func:`~qpguide.util.jit.kernel`::

    law_command(ws, n, ja_inf, position_first, c1, pffx, pffy, pfbx, pfby, wff, wfb)
        -> (saturated, finite)

from the task terms of :func:`qpguide.tasks.task_terms` to the wheel speeds,
weights and capacities in rows of the one workspace ``ws`` (:func:`workspace`;
one array, as numba cannot prune the reference counting of arrays used on some
branches only).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from qpguide.util.jit import kernel

__all__ = ["workspace", "WS_ROWS", "ROW_A", "ROW_B", "ROW_JA", "ROW_J0", "ROW_J1", "ROW_J2",
           "ROW_QMAX", "ROW_Q", "ROW_WEIGHTS", "ROW_CAPACITIES", "ROW_FACTORS", "ROW_NORMS",
           "ROW_P", "ROW_TASKS", "MIN_WIDTH", "translation_norm", "task_norms", "task_rows",
           "wheel_speeds", "weighted_command", "wheel_load"]

Array = NDArray[np.float64]

ROW_A, ROW_B, ROW_JA = 0, 1, 2
"""Rows ``J[:, 0] / qdot_max``, ``J[:, 1] / qdot_max``, ``J[:, 2] / qdot_max``."""
ROW_J0, ROW_J1, ROW_J2, ROW_QMAX = 3, 4, 5, 6
"""``J``'s columns and ``qdot_max``."""
ROW_Q = 7
"""The command ``qdot`` [rad/s] (out)."""
ROW_WEIGHTS, ROW_CAPACITIES = 8, 9
"""The reported weights and capacities, priority order (out; the first four entries)."""
ROW_FACTORS, ROW_NORMS, ROW_P = 10, 11, 12
"""Scratch: the factors a law applies, the task norms, a partial sum of tasks."""
ROW_TASKS = 13
"""First of the four rows of normalised task vectors, priority order (scratch)."""
WS_ROWS = ROW_TASKS + 4
MIN_WIDTH = 8
"""Columns beyond the wheels: room for the per-task rows of four tasks (and more)."""


@kernel
def workspace(J: Array, qmax: Array) -> tuple[Array, float]:
    """The workspace of a robot (``J`` (N, 3), limits ``qmax`` [rad/s]), and
    ``max_j |J_a,j / qdot_max_j|``."""
    n = qmax.size
    ws = np.zeros((WS_ROWS, max(n, MIN_WIDTH)))
    ja_inf = 0.0
    for j in range(n):
        m = qmax[j]
        ws[ROW_A, j] = J[j, 0] / m
        ws[ROW_B, j] = J[j, 1] / m
        g = J[j, 2] / m
        ws[ROW_JA, j] = g
        ws[ROW_J0, j] = J[j, 0]
        ws[ROW_J1, j] = J[j, 1]
        ws[ROW_J2, j] = J[j, 2]
        ws[ROW_QMAX, j] = m
        if math.fabs(g) > ja_inf:
            ja_inf = math.fabs(g)
    return ws, ja_inf


@kernel
def translation_norm(ws: Array, n: int, bx: float, by: float) -> float:
    """``||J_n,l [bx, by]||_inf``: a translation task's norm in units of the wheel limits."""
    m = 0.0
    for j in range(n):
        z = math.fabs(ws[ROW_A, j] * bx + ws[ROW_B, j] * by)
        if z > m:
            m = z
    return m


@kernel
def wheel_load(ws: Array, n: int, vx: float, vy: float, w: float) -> float:
    """``max_j |J [vx, vy, w]|_j / qdot_max_j``; NaN if a wheel speed is NaN."""
    load = 0.0
    for j in range(n):
        z = math.fabs(ws[ROW_J0, j] * vx + ws[ROW_J1, j] * vy + ws[ROW_J2, j] * w)
        z = z / ws[ROW_QMAX, j]
        if z > load or z != z:
            load = z
    return load


@kernel
def wheel_speeds(ws: Array, n: int, vx: float, vy: float, w: float,
                 clip: bool) -> tuple[bool, bool]:
    """``qdot = J [vx, vy, w]`` into the command row, clipped to ``qdot_max_j`` with ``clip``
    (for a weighted sum, the ulps of rounding beyond it); returns ``(a wheel beyond its
    limit, finite)``."""
    total = 0.0
    beyond = False
    for j in range(n):
        v = ws[ROW_J0, j] * vx + ws[ROW_J1, j] * vy + ws[ROW_J2, j] * w
        total += v
        m = ws[ROW_QMAX, j]
        if math.fabs(v) > m:
            beyond = True
        if clip:
            v = m if v > m else -m if v < -m else v
        ws[ROW_Q, j] = v
    return beyond, math.isfinite(total)


@kernel
def task_norms(ws: Array, n: int, ja_inf: float, position_first: bool, pffx: float,
               pffy: float, pfbx: float, pfby: float, wff: float, wfb: float) -> None:
    """``||qdot_h||_inf`` of the four tasks in units of the wheel limits, priority order,
    into the norms row (a rotation task's as ``|w| ja_inf``, the same float)."""
    n_pff = translation_norm(ws, n, pffx, pffy)
    n_pfb = translation_norm(ws, n, pfbx, pfby)
    n_hff = math.fabs(wff) * ja_inf
    n_hfb = math.fabs(wfb) * ja_inf
    if position_first:
        ws[ROW_NORMS, 0], ws[ROW_NORMS, 1] = n_pff, n_pfb
        ws[ROW_NORMS, 2], ws[ROW_NORMS, 3] = n_hff, n_hfb
    else:
        ws[ROW_NORMS, 0], ws[ROW_NORMS, 1] = n_hff, n_hfb
        ws[ROW_NORMS, 2], ws[ROW_NORMS, 3] = n_pff, n_pfb


@kernel
def task_rows(ws: Array, n: int, ja_inf: float, position_first: bool, pffx: float,
              pffy: float, pfbx: float, pfby: float, wff: float, wfb: float) -> None:
    """The four tasks as wheel-speed vectors normalised by the limits, priority order,
    into the task rows (``qdot_h / qdot_max``, eqs. (38)-(41) / (47)-(50)), and their
    norms into the norms row (:func:`task_norms`)."""
    first = ROW_TASKS if position_first else ROW_TASKS + 2
    second = ROW_TASKS + 2 if position_first else ROW_TASKS
    for j in range(n):
        a = ws[ROW_A, j]
        b = ws[ROW_B, j]
        g = ws[ROW_JA, j]
        ws[first, j] = a * pffx + b * pffy
        ws[first + 1, j] = a * pfbx + b * pfby
        ws[second, j] = g * wff
        ws[second + 1, j] = g * wfb
    task_norms(ws, n, ja_inf, position_first, pffx, pffy, pfbx, pfby, wff, wfb)


@kernel
def weighted_command(ws: Array, n: int, position_first: bool, pffx: float, pffy: float,
                     pfbx: float, pfby: float, wff: float, wfb: float) -> bool:
    """eq. (33): the tasks weighted by the factors row, as clipped :func:`wheel_speeds`;
    returns whether they are finite."""
    if position_first:
        a_pff, a_pfb = ws[ROW_FACTORS, 0], ws[ROW_FACTORS, 1]
        a_wff, a_wfb = ws[ROW_FACTORS, 2], ws[ROW_FACTORS, 3]
    else:
        a_wff, a_wfb = ws[ROW_FACTORS, 0], ws[ROW_FACTORS, 1]
        a_pff, a_pfb = ws[ROW_FACTORS, 2], ws[ROW_FACTORS, 3]
    return wheel_speeds(ws, n, a_pff * pffx + a_pfb * pfbx, a_pff * pffy + a_pfb * pfby,
                        a_wff * wff + a_wfb * wfb, True)[1]
