"""What every plant is: a robot's physics, validated once, started for each run.

A :class:`Plant` is built for one robot with its options, which it checks at
construction (an unknown option is refused by :func:`qpguide.sim.plants.make_plant`,
a bad value by the plant). :meth:`Plant.start` begins a run from a pose at
rest with a guidance period and returns a :class:`PlantRun`, which the
simulator drives step by step:

1. :meth:`PlantRun.measured_pose` -- the pose the guidance law sees at ``t_k``
   (the truth, or a delayed, noisy or estimated one);
2. :meth:`PlantRun.advance` -- hold the command ``qdot_cmd`` over ``[t_k, t_{k+1})``;
   afterwards :attr:`PlantRun.pose`, :attr:`~PlantRun.twist` and
   :attr:`~PlantRun.qdot` are the true values at ``t_{k+1}``;
3. :meth:`PlantRun.finish` -- the plant's own time series and metadata.

The simulator (:func:`qpguide.simulate`) records everything in one
:class:`~qpguide.sim.recorder.Recorder`, whatever the plant.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from qpguide.robot.model import Robot

__all__ = ["Plant", "PlantRun"]

Array = NDArray[np.float64]


class PlantRun(ABC):
    """One run of a plant (see the module docstring).

    Attributes
    ----------
    pose : tuple of 3 floats
        True pose ``(x, y, phi)`` at the current instant [m, m, rad]; ``phi``
        is not wrapped.
    twist : tuple of 3 floats
        True body twist ``(vx, vy, w)`` held or reached over the last step
        (see :attr:`rigid_twist`).
    qdot : sequence of N floats or None
        True wheel speeds [rad/s]; ``None`` when they are ``J xi`` of the twist
        (no slip, rigid chassis: the recorder computes them once).
    """

    pose: tuple[float, float, float]
    twist: tuple[float, float, float]
    qdot: Sequence[float] | Array | None
    measures_truth: ClassVar[bool] = False
    """``True``: :meth:`measured_pose` is always :attr:`pose` (no sensor model); the
    simulator then reads :attr:`pose` instead of calling it. A subclass that
    overrides :meth:`measured_pose` (or :meth:`advance`, for :attr:`rigid_twist`)
    sets the flag back to ``False``."""
    rigid_twist: ClassVar[bool] = False
    """``True``: :attr:`twist` is always the rigid-body projection ``J^+ qdot_cmd`` of
    the step's command, summed in wheel order
    (:func:`~qpguide.robot.kinematics.twist_map`); the recorder then forms
    the twists from the commands at the end instead of recording them."""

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
    """A plant type bound to a robot (see the module docstring).

    Parameters
    ----------
    robot : Robot
        The true robot; the controller may hold another model of it.

    Attributes
    ----------
    name : str
        Registry name (``"kinematic"``, ``"dynamic"``, ``"mujoco"``).
    extra_options : tuple of str
        Keyword options the constructor passes on through ``**kwargs`` (so its
        signature does not list them), for :func:`qpguide.sim.plants.plant_options`.
    """

    name: ClassVar[str] = ""
    extra_options: ClassVar[tuple[str, ...]] = ()

    def __init__(self, robot: Robot) -> None:
        robot.require_regular()
        self.robot = robot

    @abstractmethod
    def start(self, pose0: tuple[float, float, float], dt: float, n_steps: int) -> PlantRun:
        """Begin a run at rest at ``pose0`` with guidance period ``dt`` [s].

        Raises
        ------
        OptionError
            An option that does not fit this period (e.g. a low-level rate
            that does not divide it).
        """

    def describe(self) -> dict[str, Any]:
        """The plant's name and options (JSON-able), for result metadata."""
        return {"plant": self.name}
