"""``"sigma"``: the paper's task-priority saturation law, eqs. (31)-(34).

:func:`sigma_command` is the law's arithmetic for one run, written once: the
controller runs it compiled, and ``simulate_batch`` inlines it into its loop
over runs (:mod:`qpguide.guidance.workspace`).
"""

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
    """``qdot_d = sum_h qdot_h sigma(||qdot_h||_inf, c_h)``, eqs. (31)-(34), for one run.

    The task norms (:func:`~qpguide.guidance.workspace.task_norms`), each
    task's weight and the capacity left by :func:`~qpguide.saturation.sigma_step`
    from ``c_1 = c1``, and the weighted command held within the bound; the
    reported weights are 0 for an idle task (norm below
    :data:`~qpguide.saturation.IDLE_TASK`). Returns ``(saturated, finite)``.
    """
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
    (heading priority); capacities by eq. (34) with ``c_1 = 1`` (the whole
    wheel-speed limit; see :mod:`qpguide.saturation` for per-wheel limits).
    ``||qdot||_inf <= qdot_max`` holds at every step, eq. (35).

    ``weights``: ``sigma(||qdot_h||_inf, c_h)`` of eq. (33), the factor the
    command multiplies task ``h`` by, in ``[0, 1]``; an idle task (norm below
    :data:`~qpguide.saturation.IDLE_TASK` of the limit) reports 0, as eq. (31)
    gives a zero task, although the command may carry it with factor 1 (what
    it adds is below ``IDLE_TASK`` of the limit). ``capacities``: ``c_h`` of
    eq. (34), as the law computes them (``docs/method.md``, "Weights").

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
