"""The kinematic plant: the wheels realise every command at once, without slip.

The body twist of a command is the rigid-body projection ``J^+ qdot_cmd``
(for N > 3 a command outside ``range(J)`` makes the wheels fight, and the
chassis takes the least-squares twist), held over the step; the pose moves
exactly under it (:func:`~qpguide.robot.kinematics.integrate_pose`). The
guidance sees the true pose.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.robot.kinematics import integrate_pose, twist_map
from qpguide.robot.model import Robot
from qpguide.sim.plants.base import Plant, PlantRun

__all__ = ["KinematicPlant"]

Array = NDArray[np.float64]


class _KinematicRun(PlantRun):
    rigid_twist = True  # J^+ qdot_cmd: the recorder forms the twists from the commands
    measures_truth = True  # the guidance sees the true pose

    def __init__(self, robot: Robot, pose0: tuple[float, float, float], dt: float) -> None:
        # summed in wheel order, as simulate_batch sums it: the same bits
        self._twist_of = twist_map(robot.J_pinv)
        self._dt = dt
        self.pose = pose0
        self.twist = (0.0, 0.0, 0.0)
        self.qdot = None

    def measured_pose(self) -> tuple[float, float, float]:
        return self.pose

    def advance(self, k: int, qdot_cmd: Array) -> None:
        vx, vy, w = self._twist_of(qdot_cmd)
        self.twist = (vx, vy, w)
        x, y, phi = self.pose
        self.pose = integrate_pose(x, y, phi, vx, vy, w, self._dt)

    def finish(self) -> tuple[dict[str, Any], dict[str, Array]]:
        return {"plant": "kinematic"}, {}


class KinematicPlant(Plant):
    """The kinematic plant (module docstring); it has no options."""

    name = "kinematic"

    def start(self, pose0: tuple[float, float, float], dt: float, n_steps: int) -> PlantRun:
        return _KinematicRun(self.robot, pose0, dt)
