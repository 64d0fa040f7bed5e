"""What every low-level loop is: wheel-speed references in, motor voltages out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

from qpguide import validate
from qpguide.robot.dynamics import DynamicModel

__all__ = ["LowLevelController"]


class LowLevelController(ABC):
    """A discrete wheel-speed servo running at ``1 / period``.

    Parameters
    ----------
    model : DynamicModel
        The plant.
    period : float
        Sample period [s].

    Notes
    -----
    :meth:`voltage` is called once per period with Python lists of floats (the simulator's
    innermost loop: for N = 3..6 plain floats are several times faster than numpy).
    """

    name: ClassVar[str] = ""

    def __init__(self, model: DynamicModel, period: float) -> None:
        self.model = model
        self.period = validate.positive("period", period, "s")
        self.n_wheels = model.n_wheels

    @abstractmethod
    def reset(self) -> None:
        """Forget the state of a previous run."""

    @abstractmethod
    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        """Motor voltages [V] for one period, within the supply, from the wheel-speed
        reference [rad/s], its derivative [rad/s^2] (zero for a held reference) and the
        measured wheel speeds [rad/s]."""

    def describe(self) -> dict[str, Any]:
        """Options and gains, for result metadata (JSON-able)."""
        return {"name": self.name, "period": self.period}
