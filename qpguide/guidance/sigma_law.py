"""``"sigma"``: the paper's task-priority saturation law, eqs. (31)-(34)."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from qpguide.guidance.base import TaskGuidance, first_capacity
from qpguide.robot.model import Robot
from qpguide.saturation import report_weights, saturation_weights

__all__ = ["SigmaGuidance"]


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

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, c1: float = 1.0) -> None:
        super().__init__(robot, priority, kr, kphi)
        self.c1 = first_capacity(c1)

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "c1": self.c1}

    def _weights(self, norms: tuple[float, float, float, float]
                 ) -> tuple[float, float, float, float]:
        w, c = saturation_weights(norms, self.c1)
        self.weights = report_weights(w, norms)
        self.capacities = c
        self.saturated = any(wi < 1.0 and n > 0.0 for wi, n in zip(w, norms, strict=True))
        return (w[0], w[1], w[2], w[3])
