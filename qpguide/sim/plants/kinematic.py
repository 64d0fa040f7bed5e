"""The kinematic plant: the wheels realise every command at once, without slip.

The body twist is ``J^+ qdot_cmd`` (for N > 3 the least-squares twist of a command outside
``range(J)``), held over the step, and the pose moves exactly under it
(:func:`~qpguide.robot.kinematics.integrate_pose`); the guidance sees the true pose.
Actuation timing (:class:`~qpguide.sim.plants.base.ActuationTiming`) counts whole
guidance periods.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import OptionError
from qpguide.robot.kinematics import integrate_pose, twist_map
from qpguide.robot.model import Robot
from qpguide.sim.plants.base import (
    ActuationTiming,
    Plant,
    PlantRun,
    SetpointQueue,
    actuation_timing,
)
from qpguide.sim.sensing import estimate_offset

__all__ = ["KinematicPlant"]

Array = NDArray[np.float64]


class _KinematicRun(PlantRun):
    measures_truth = True  # the guidance sees the true pose

    def __init__(self, robot: Robot, pose0: tuple[float, float, float], dt: float,
                 queue: SetpointQueue | None, timing: ActuationTiming) -> None:
        # summed in wheel order, as simulate_batch sums it: the same bits
        self._twist_of = twist_map(robot.J_pinv)
        self._dt = dt
        self.queue = queue
        # without a queue the twist is J^+ qdot_cmd: the recorder forms it from the commands
        self.rigid_twist = queue is None
        self.pose = pose0
        self.twist = (0.0, 0.0, 0.0)
        self.qdot = None
        self.meta: dict[str, Any] = {"plant": "kinematic"}
        if queue is not None:
            self.meta.update(timing.describe())

    def measured_pose(self) -> tuple[float, float, float]:
        return self.pose

    def advance(self, k: int, qdot_cmd: Array) -> None:
        if self.queue is not None:  # the wheels realise an earlier command
            late = self.queue.step(k, qdot_cmd.tolist())
            if late is not None:
                qdot_cmd = np.asarray(late[0], dtype=float)
        vx, vy, w = self._twist_of(qdot_cmd)
        self.twist = (vx, vy, w)
        x, y, phi = self.pose
        self.pose = integrate_pose(x, y, phi, vx, vy, w, self._dt)

    def finish(self) -> tuple[dict[str, Any], dict[str, Array]]:
        return dict(self.meta), {}


class KinematicPlant(Plant):
    """The kinematic plant (module docstring).

    Parameters
    ----------
    robot : Robot
    actuation_delay, start_delay : float
        [s], whole numbers of guidance periods
        (:class:`~qpguide.sim.plants.base.ActuationTiming`).
    estimate_error : (float, float, float)
        Only ``(0, 0, 0)``: this plant feeds back the true pose.
    """

    name = "kinematic"

    def __init__(self, robot: Robot, *, actuation_delay: float = 0.0, start_delay: float = 0.0,
                 estimate_error: Any = (0.0, 0.0, 0.0)) -> None:
        super().__init__(robot)
        self.actuation = actuation_timing(actuation_delay, start_delay)
        if any(estimate_offset(estimate_error)):
            raise OptionError("estimate_error: the kinematic plant feeds back the true pose, "
                              "which has no estimate to start wrong; use plant='dynamic' or "
                              "'mujoco' with feedback='odometry' or 'odometry+camera'")

    def start(self, pose0: tuple[float, float, float], dt: float, n_steps: int) -> PlantRun:
        a = self.actuation
        queue = None
        if a.active:
            delay, start = a.periods(dt, "guidance periods")
            queue = SetpointQueue(delay, start, 1, [0.0] * self.robot.n_wheels)
        return _KinematicRun(self.robot, pose0, dt, queue, a)

    def describe(self) -> dict[str, Any]:
        """The plant's name and, where set, its actuation timing."""
        timing = self.actuation.describe() if self.actuation.active else {}
        return {**super().describe(), **timing}
