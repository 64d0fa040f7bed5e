"""What every plant is: a robot's physics, validated once, started for each run.

A :class:`Plant` checks its options when built (unknown ones are refused by
:func:`qpguide.sim.plants.make_plant`); :meth:`Plant.start` returns a :class:`PlantRun`,
which the simulator drives step by step (:meth:`~PlantRun.measured_pose`,
:meth:`~PlantRun.advance`, then :meth:`~PlantRun.finish`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError
from qpguide.robot.model import Robot

__all__ = ["Plant", "PlantRun", "ActuationTiming", "actuation_timing", "whole_periods",
           "SetpointQueue", "IdCache"]

Array = NDArray[np.float64]
T = TypeVar("T")


class PlantRun(ABC):
    """One run of a plant (module docstring); after :meth:`advance` of step ``k`` the
    attributes are the true values at ``t_{k+1}``.

    Attributes
    ----------
    pose : tuple of 3 floats
        True pose ``(x, y, phi)`` now [m, m, rad]; ``phi`` is not wrapped.
    twist : tuple of 3 floats
        True body twist ``(vx, vy, w)`` held or reached over the last step.
    qdot : sequence of N floats or None
        True wheel speeds [rad/s]; ``None`` when they are ``J xi`` of the twist (the
        recorder forms them).
    """

    pose: tuple[float, float, float]
    twist: tuple[float, float, float]
    qdot: Sequence[float] | Array | None
    measures_truth: ClassVar[bool] = False
    """``True``: :meth:`measured_pose` is always :attr:`pose`, which the simulator reads
    instead."""
    rigid_twist: bool = False
    """``True``: :attr:`twist` is always ``J^+ qdot_cmd`` summed in wheel order, which the
    recorder forms at the end."""

    @abstractmethod
    def measured_pose(self) -> tuple[float, float, float]:
        """The pose the guidance law sees at the current instant."""

    @abstractmethod
    def advance(self, k: int, qdot_cmd: Array) -> None:
        """Hold ``qdot_cmd`` [rad/s] over guidance step ``k``."""

    @abstractmethod
    def finish(self) -> tuple[dict[str, Any], dict[str, Array]]:
        """``(meta, signals)``: the plant's metadata (JSON-able) and its time series."""


class Plant(ABC):
    """A plant type bound to a robot (module docstring).

    Parameters
    ----------
    robot : Robot
        The true robot; the controller may hold another model of it.

    Attributes
    ----------
    name : str
        Registry name (``"kinematic"``, ``"dynamic"``, ``"mujoco"``).
    extra_options : tuple of str
        Options the constructor takes through ``**kwargs``
        (:func:`qpguide.sim.plants.plant_options`).
    """

    name: ClassVar[str] = ""
    extra_options: ClassVar[tuple[str, ...]] = ()

    def __init__(self, robot: Robot) -> None:
        robot.require_regular()
        self.robot = robot

    @abstractmethod
    def start(self, pose0: tuple[float, float, float], dt: float, n_steps: int) -> PlantRun:
        """Begin a run at rest at ``pose0`` with guidance period ``dt`` [s]; an
        :class:`OptionError` for an option that does not fit the period."""

    def describe(self) -> dict[str, Any]:
        """The plant's name and options (JSON-able), for result metadata."""
        return {"plant": self.name}


@dataclass(frozen=True)
class ActuationTiming:
    """When the wheel set-points reach the wheels.

    Attributes
    ----------
    actuation_delay : float
        Latency [s] from a command to the loop that realises it (the low-level loop,
        or the kinematic plant's wheels): whole periods of that loop, zero set-points
        at the start.
    start_delay : float
        Dead time [s] at the start: zero set-points while the reference clock and the
        guidance run.
    """

    actuation_delay: float = 0.0
    start_delay: float = 0.0

    @property
    def active(self) -> bool:
        return self.actuation_delay > 0.0 or self.start_delay > 0.0

    def describe(self) -> dict[str, float]:
        """The options as result metadata."""
        return {"actuation_delay": self.actuation_delay, "start_delay": self.start_delay}

    def periods(self, period: float, what: str) -> tuple[int, int]:
        """Both delays in whole periods ``period`` [s] of ``what`` (:func:`whole_periods`)."""
        return (whole_periods("actuation_delay", self.actuation_delay, period, what),
                whole_periods("start_delay", self.start_delay, period, what))


def actuation_timing(actuation_delay: Any = 0.0, start_delay: Any = 0.0) -> ActuationTiming:
    """Validate the actuation timing options (finite and >= 0 [s]); whole numbers of
    periods are checked when a run starts (:func:`whole_periods`)."""
    return ActuationTiming(validate.nonnegative("actuation_delay", actuation_delay, "s"),
                           validate.nonnegative("start_delay", start_delay, "s"))


def whole_periods(name: str, value: float, period: float, what: str) -> int:
    """``value / period`` [s / s] if it is a whole number, else an :class:`OptionError`
    naming the option ``name``, the periods (``what``) and the nearest valid values."""
    n = validate.whole_multiple(value, period, tol=1e-9 * max(period, value))
    if n is None:
        below = math.floor(value / period) * period
        above = math.ceil(value / period) * period
        raise OptionError(f"{name}: {value} s is not a whole number of {what} ({period:g} s); "
                          f"use {below:.6g} s or {above:.6g} s")
    return n


class SetpointQueue:
    """The set-point each period of a run's actuation loop receives (:class:`ActuationTiming`):
    period ``i = k P + j`` of step ``k`` (``P = per_step``) receives the command of step
    ``(i - delay) // P``, or ``zeros`` while ``i < delay`` or ``i < start`` [periods]."""

    def __init__(self, delay: int, start: int, per_step: int, zeros: list[float]) -> None:
        self.delay, self.start, self.per_step = delay, start, per_step
        self.zeros = zeros
        self._cmds: deque[Any] = deque(maxlen=delay // per_step + 2)
        self._first = 0  # the step of self._cmds[0]

    def step(self, k: int, qref: Any) -> list[Any] | None:
        """The set-points of the ``P`` periods of step ``k`` whose command is ``qref``;
        ``None`` when every one receives ``qref`` itself."""
        if len(self._cmds) == self._cmds.maxlen:
            self._first += 1
        self._cmds.append(qref)
        P, d = self.per_step, self.delay
        i0 = k * P
        if d == 0 and i0 >= self.start:
            return None
        lo = max(d, self.start)
        cmds, first = self._cmds, self._first
        return [self.zeros if i < lo else cmds[(i - d) // P - first] for i in range(i0, i0 + P)]


class IdCache(Generic[T]):
    """The last ``size`` values built, keyed by the ids of the objects they were built from
    and held with them, so that a new object at a dead one's id never gets its value."""

    def __init__(self, size: int = 16) -> None:
        self.size = size
        self._entries: dict[tuple[Any, ...], tuple[tuple[Any, ...], T]] = {}

    def get(self, owners: tuple[Any, ...], key: tuple[Any, ...], build: Callable[[], T]) -> T:
        """The value for ``owners`` and ``key`` (hashable), built by ``build()`` if missing."""
        full = (*(id(o) for o in owners), *key)
        hit = self._entries.get(full)
        if hit is not None and all(a is b for a, b in zip(hit[0], owners, strict=True)):
            return hit[1]
        value = build()
        if len(self._entries) >= self.size:
            self._entries.pop(next(iter(self._entries)))
        self._entries[full] = (owners, value)
        return value
