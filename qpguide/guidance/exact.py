"""``"exact"``: exact sequential priority scaling (the lexicographic optimum of the weights).

Same task lists as the paper's law (eqs. (38)-(41), (47)-(50)); the weight of
task ``h`` is the largest ``alpha_h`` in ``[0, 1]`` such that
``|sum_{k<=h} alpha_k qdot_k|_j <= qdot_max_j`` on every wheel, given the
weights of the tasks above it (a ratio test per wheel). Never more conservative
than ``sigma``, whose triangle inequality
``||sum_k alpha_k qdot_k||_inf <= sum_k alpha_k ||qdot_k||_inf`` reserves capacity
that no wheel needs.

With ``a_max`` the ratio test runs on the speed bound alone, and the change from
the previous command is then scaled onto the acceleration box
(:meth:`~qpguide.limits.WheelAccelerationLimit.limit_change`), which keeps the
task structure: a ratio test on the box itself (which need not contain zero)
reversed the priorities on the paper start (Volksbot, circle, traction bounds).
Weights and capacities: ``docs/method.md``, "Weights".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.guidance.base import TaskGuidance, first_capacity
from qpguide.guidance.workspace import (
    MIN_WIDTH,
    ROW_CAPACITIES,
    ROW_FACTORS,
    ROW_NORMS,
    ROW_P,
    ROW_TASKS,
    ROW_WEIGHTS,
    task_rows,
    weighted_command,
)
from qpguide.limits import CommandHistory, acceleration_limit
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.saturation import IDLE_TASK
from qpguide.util.jit import compiled, kernel

__all__ = ["ExactGuidance", "exact_command", "sequential_scaling", "exact_weights",
           "RELATIVE_ZERO"]

RELATIVE_ZERO = 1e-13
"""Task entries below this fraction of the task's largest entry count as zero."""


@kernel
def sequential_scaling(ws: NDArray[np.float64], n: int, n_tasks: int, c1: float) -> bool:
    """The ratio test: each task's largest weight given the weighted sum of those above.

    Parameters
    ----------
    ws : array
        A workspace (:mod:`qpguide.guidance.workspace`) whose task rows and
        norms row hold the ``n_tasks`` normalised task vectors and their norms,
        priority order. Receives the factors the command uses, the reported
        weights (0 for an idle task) and capacities (headroom before each task).
    n, n_tasks : int
        Wheels and tasks.
    c1 : float
        Bound on every normalised wheel speed.

    Returns
    -------
    bool
        A non-zero task was scaled down.

    Notes
    -----
    With ``p`` the weighted sum of the tasks above, ``-c1 <= p_j + alpha v_j <= c1``
    gives ``alpha <= (c1 - p_j) / v_j`` for ``v_j > 0`` and ``(-c1 - p_j) / v_j``
    for ``v_j < 0``; ``alpha`` is the minimum of these and 1, and the test stops
    at the first ratio ``<= 0``.
    """
    nc1 = -c1
    load = 0.0  # max_j |p_j|
    saturated = False
    for j in range(n):
        ws[ROW_P, j] = 0.0
    for h in range(n_tasks):
        row = ROW_TASKS + h
        vmax = ws[ROW_NORMS, h]
        cap = c1 - load
        ws[ROW_CAPACITIES, h] = cap if cap >= IDLE_TASK else 0.0
        ws[ROW_FACTORS, h] = 0.0
        ws[ROW_WEIGHTS, h] = 0.0
        if vmax == 0.0:
            continue
        if load + vmax <= c1:  # fits on every wheel whatever the signs
            alpha = 1.0
        elif load == 0.0:
            alpha = c1 / vmax
            saturated = True
        else:
            alpha = 1.0
            # Entries at rounding level (a wheel without lever arm for this task) must not
            # block the task on a wheel that sits at the bound.
            tiny = RELATIVE_ZERO * vmax
            ntiny = -tiny
            for j in range(n):
                vj = ws[row, j]
                pj = ws[ROW_P, j]
                if vj > tiny:
                    r = (c1 - pj) / vj
                elif vj < ntiny:
                    r = (nc1 - pj) / vj
                else:
                    continue
                if r < alpha:
                    alpha = r
                    if r <= 0.0:
                        break
            if alpha < 1.0:
                saturated = True
            if alpha <= 0.0:  # < 0 from rounding only: p is within the bound
                continue
        ws[ROW_FACTORS, h] = alpha
        if vmax >= IDLE_TASK:
            ws[ROW_WEIGHTS, h] = alpha
        if h == n_tasks - 1:
            break
        if load == 0.0 and alpha == 1.0:  # 0 + 1 v_j is v_j (up to the sign of a zero)
            for j in range(n):
                ws[ROW_P, j] = ws[row, j]
            load = vmax
            continue
        load = 0.0
        for j in range(n):
            z = ws[ROW_P, j] + alpha * ws[row, j]
            ws[ROW_P, j] = z
            if z > load:
                load = z
            elif -z > load:
                load = -z
    return saturated


@kernel
def exact_command(ws: NDArray[np.float64], n: int, ja_inf: float, position_first: bool,
                  c1: float, pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                  wfb: float) -> tuple[bool, bool]:
    """``exact``'s command for one run without ``a_max``: :func:`sequential_scaling` of
    the four tasks. Returns ``(saturated, finite)``."""
    task_rows(ws, n, ja_inf, position_first, pffx, pffy, pfbx, pfby, wff, wfb)
    saturated = sequential_scaling(ws, n, 4, c1)
    return saturated, weighted_command(ws, n, position_first, pffx, pffy, pfbx, pfby, wff, wfb)


def exact_weights(tasks: Sequence[Sequence[float]], c1: float = 1.0
                  ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Largest sequential weights that keep every normalised wheel speed within ``c1``.

    Parameters
    ----------
    tasks : sequence of (N,) sequences
        Task wheel speeds normalised by each wheel's limit, highest priority first.
    c1 : float
        Bound on every normalised wheel speed, ``(0, 1]``.

    Returns
    -------
    weights, capacities : tuple of float
        As :class:`ExactGuidance` reports them (:func:`sequential_scaling`).
    """
    vectors = [[float(x) for x in v] for v in tasks]
    norms = [max(max(v), -min(v)) for v in vectors]
    n_tasks = len(vectors)
    n = len(vectors[0]) if n_tasks else 0
    ws = np.zeros((ROW_TASKS + max(n_tasks, 1), max(n, n_tasks, MIN_WIDTH)))
    for h, v in enumerate(vectors):
        ws[ROW_TASKS + h, :n] = v
        ws[ROW_NORMS, h] = norms[h]
    compiled(sequential_scaling)(ws, n, n_tasks, float(c1))
    return tuple(ws[ROW_WEIGHTS, :n_tasks].tolist()), tuple(ws[ROW_CAPACITIES, :n_tasks].tolist())


class ExactGuidance(TaskGuidance):
    """Exact sequential priority scaling; see the module docstring.

    Parameters
    ----------
    c1 : float
        Fraction of each wheel's limit available, ``(0, 1]``.
    a_max : float, (N,) array_like or "traction", optional
        Wheel acceleration limit [rad/s^2] over the time since the previous
        command (:mod:`qpguide.limits`); ``"traction"``: the bounds of
        :func:`~qpguide.limits.traction_acceleration_limit`.
    """

    name = "exact"
    kernel = staticmethod(exact_command)
    batch_options = ("c1",)

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, c1: float = 1.0,
                 a_max: float | ArrayLike | str | None = None) -> None:
        super().__init__(robot, priority, kr, kphi)
        self.c1 = first_capacity(c1)
        self.accel_limit = acceleration_limit(a_max, robot)
        self.history = CommandHistory(robot.n_wheels)
        self._qmax_arr = np.array(robot.qdot_max, dtype=float)

    def reset(self) -> None:
        super().reset()
        self.history.reset(self.run_period)

    def describe(self) -> dict[str, Any]:
        acc = self.accel_limit
        return {**super().describe(), "c1": self.c1,
                "a_max": None if acc is None else acc.describe()}

    def batchable(self) -> bool:
        """Batchable without an acceleration limit only."""
        return super().batchable() and self.accel_limit is None

    def command(self, t: float, pose: Sequence[float], reference: Reference
                ) -> NDArray[np.float64]:
        q = self._law_command(self.task_terms(t, pose, reference))
        if self.accel_limit is None:
            return q
        elapsed = self.history.elapsed(t, "exact")
        limited = self.accel_limit.limit_change(q, self.history.qdot_prev, elapsed,
                                                self._qmax_arr)
        if limited is not q:
            self.saturated = True
            q = limited
        self.history.remember(q, t)
        return q
