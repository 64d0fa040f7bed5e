"""``"sigma"``: the paper's task-priority saturation law, eqs. (31)-(34)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.guidance.base import TaskGuidance, first_capacity
from qpguide.guidance.workspace import (
    ROW_CAPACITIES,
    ROW_FACTORS,
    ROW_NORMS,
    ROW_WEIGHTS,
    task_norms,
    weighted_command,
)
from qpguide.robot.model import Robot
from qpguide.saturation import IDLE_TASK, sigma_step
from qpguide.util.jit import kernel

__all__ = ["SigmaGuidance", "sigma_command"]


@kernel
def sigma_command(ws: NDArray[np.float64], n: int, ja_inf: float, position_first: bool,
                  c1: float, pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                  wfb: float) -> tuple[bool, bool]:
    """``qdot_d = sum_h qdot_h sigma(||qdot_h||_inf, c_h)``, eqs. (31)-(34), for one run
    (:func:`~qpguide.saturation.sigma_step` from ``c_1 = c1``). Returns ``(saturated,
    finite)``."""
    task_norms(ws, n, ja_inf, position_first, pffx, pffy, pfbx, pfby, wff, wfb)
    c = c1
    saturated = False
    for h in range(4):
        x = ws[ROW_NORMS, h]
        ws[ROW_CAPACITIES, h] = c
        w, c, scaled = sigma_step(x, c)
        ws[ROW_FACTORS, h] = w
        ws[ROW_WEIGHTS, h] = w if x >= IDLE_TASK else 0.0
        saturated = saturated or scaled
    return saturated, weighted_command(ws, n, position_first, pffx, pffy, pfbx, pfby, wff, wfb)


class SigmaGuidance(TaskGuidance):
    """Indiveri's closed-form law: ``qdot_d = sum_h qdot_h sigma(||qdot_h||_inf, c_h)``.

    Tasks in the order of eqs. (38)-(41) (position priority) or (47)-(50)
    (heading priority), capacities by eq. (34); ``||qdot||_inf <= qdot_max`` at
    every step, eq. (35). Weights: ``docs/method.md``, "Weights".

    Parameters
    ----------
    c1 : float
        Capacity of the first task as a fraction of the limit, ``(0, 1]``.
        The paper's convergence argument uses ``c1 = 1``.
    """

    name = "sigma"
    kernel = staticmethod(sigma_command)
    batch_options = ("c1",)

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, c1: float = 1.0) -> None:
        super().__init__(robot, priority, kr, kphi)
        self.c1 = first_capacity(c1)

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "c1": self.c1}
