"""The one recorder of a closed-loop run: fills the arrays of a :class:`SimResult`.

Every plant writes its states through :meth:`Recorder.state` and the
simulator writes each command through :meth:`Recorder.command`; the result
is assembled once, with the reference sampled at the guidance instants and
the errors formed from the true poses.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.base import GuidanceLaw
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult
from qpguide.tasks import wrap_angle
from qpguide.util.jsonable import jsonable

__all__ = ["Recorder"]

Array = NDArray[np.float64]


class Recorder:
    """Preallocated time series of a run of ``n_steps`` guidance steps.

    Parameters
    ----------
    n_steps : int
        ``K``, guidance steps.
    n_wheels : int
    n_tasks : int
        Length of the controller's ``weights`` and ``capacities``.
    pose0 : (3,) sequence
        Initial pose.
    """

    def __init__(self, n_steps: int, n_wheels: int, n_tasks: int, pose0: Sequence[float]
                 ) -> None:
        K, N = n_steps, n_wheels
        self.pose = np.empty((K + 1, 3))
        self.pose[0] = pose0
        self.qdot_cmd = np.empty((K, N))
        self.qdot = np.empty((K, N))
        self.twist = np.empty((K, 3))
        self.weights = np.empty((K, n_tasks))
        self.capacities = np.empty((K, n_tasks))
        self.saturated = np.empty(K, dtype=bool)
        self.solve_time = np.empty(K)
        self.rigid_wheels = False

    def command(self, k: int, qdot_cmd: Array, controller: GuidanceLaw, solve_time: float
                ) -> None:
        """Record the command of step ``k`` and what the controller reports about it."""
        self.qdot_cmd[k] = qdot_cmd
        self.weights[k] = controller.weights
        self.capacities[k] = controller.capacities
        self.saturated[k] = controller.saturated
        self.solve_time[k] = solve_time

    def state(self, k: int, pose: Sequence[float], twist: Sequence[float],
              qdot: Sequence[float] | Array | None) -> None:
        """Record the true state at ``t_{k+1}``: pose, body twist and wheel speeds.

        ``qdot = None``: the wheels roll without slip on a rigid chassis, so their
        speeds are ``J xi`` of the recorded twist (filled in once, at the end).
        """
        self.pose[k + 1] = pose
        self.twist[k] = twist
        if qdot is None:
            self.rigid_wheels = True
        else:
            self.qdot[k] = qdot

    def result(self, robot: Robot, controller: GuidanceLaw, reference: Reference, dt: float,
               meta: dict[str, Any], signals: dict[str, Array]) -> SimResult:
        """Sample the reference, form the errors and build the :class:`SimResult`."""
        n = self.qdot_cmd.shape[0]
        if self.rigid_wheels:
            self.qdot = self.twist @ robot.J.T
        t = np.arange(n + 1, dtype=float) * dt
        ref_r = np.empty((n + 1, 2))
        ref_rdot = np.empty((n + 1, 2))
        ref_phi = np.empty(n + 1)
        ref_phidot = np.empty(n + 1)
        for k in range(n + 1):
            s = reference(float(t[k]))
            ref_r[k] = s.r
            ref_rdot[k] = s.rdot
            ref_phi[k] = s.phi
            ref_phidot[k] = s.phidot
        e = ref_r - self.pose[:, :2]
        e_phi = np.array([wrap_angle(a) for a in (ref_phi - self.pose[:, 2])])
        full_meta = {
            "robot": robot.name,
            "robot_source": robot.source,
            "controller": controller.name,
            "priority": controller.priority if controller.uses_priority else "none",
            "dt": dt,
            "controller_options": jsonable(controller.describe()),
        }
        full_meta.update(meta)
        return SimResult(
            t=t, pose=self.pose, ref_r=ref_r, ref_rdot=ref_rdot, ref_phi=ref_phi,
            ref_phidot=ref_phidot, e_r=np.hypot(e[:, 0], e[:, 1]), e_phi=e_phi,
            qdot_cmd=self.qdot_cmd, qdot=self.qdot, twist=self.twist, weights=self.weights,
            capacities=self.capacities, saturated=self.saturated, solve_time=self.solve_time,
            qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
            fallbacks=int(controller.fallbacks), meta=full_meta, signals=signals,
        )
