"""The one recorder of a closed-loop run: collects the time series of a :class:`SimResult`.

The simulator writes what each command and each plant step produce through the
recorder's *sinks* (:meth:`Recorder.command_sinks`, :meth:`Recorder.state_sinks`),
whatever the plant, and the result is assembled once at the end, the errors formed from
the true poses and the reference samples those the law used
(:attr:`~qpguide.guidance.base.GuidanceLaw.inputs`; the others are sampled at the end).
A step's values go at once into :class:`array.array` buffers of C doubles, mostly as one
row packed by one :class:`struct.Struct` call: Python floats kept to the end cost far
more, and wake the garbage collector.
"""

from __future__ import annotations

import struct
from array import array
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.base import GuidanceLaw
from qpguide.references import Reference
from qpguide.robot.kinematics import twists
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult
from qpguide.tasks import wrap_angles
from qpguide.util.jsonable import jsonable

__all__ = ["Recorder", "REFERENCE_FIELDS", "run_meta"]

Array = NDArray[np.float64]

REFERENCE_FIELDS = 6
"""Floats of a reference sample as the recorder keeps it: ``r``, ``rdot``, ``phi``, ``phidot``."""


class Recorder:
    """The time series of a run of ``n_steps`` guidance steps of ``n_wheels`` wheels and
    ``n_tasks`` tasks, recorded through the *sinks*: bound methods of buffers, called
    directly by the loop.

    Attributes
    ----------
    pack_row : callable
        ``pack_row(x, y, phi, *qdot_cmd, *weights, *capacities, saturated, solve_time,
        x_d, y_d, xdot_d, ydot_d, phi_d, phidot_d) -> bytes``: a step's row for the
        ``row`` sink (:class:`struct.error` for values of another length, or not numbers).
    """

    def __init__(self, n_steps: int, n_wheels: int, n_tasks: int) -> None:
        self.n_steps = n_steps
        self.n_wheels = n_wheels
        self.n_tasks = n_tasks
        self.row_size = 3 + n_wheels + 2 * n_tasks + 2 + REFERENCE_FIELDS
        self.pack_row = struct.Struct(f"{self.row_size}d").pack
        self._rows = array("d")
        self._unreported: list[int] = []
        self._final_pose: list[float] | None = None
        self._twists = array("d")
        self._qdots: list[Sequence[float] | Array] = []

    def command_sinks(self) -> tuple[Callable[[bytes], None], Callable[[int], None]]:
        """Where the loop puts what each step produces before the plant moves: ``row``
        takes the step's :attr:`pack_row` (the reference sample NaN where the law reported
        none), ``unreported`` takes ``k`` when the law did not report its sample of
        ``t_k``."""
        return self._rows.frombytes, self._unreported.append

    def state_sinks(self) -> tuple[Callable[[list[float]], None],
                                   Callable[[Sequence[float] | Array], None]]:
        """Where the loop puts what the plant reports after a step beyond its pose:
        ``twist`` takes its body twist (a list of 3 floats) unless it is
        :attr:`~qpguide.sim.plants.base.PlantRun.rigid_twist`, ``qdot`` its wheel speeds (a
        new array each step) unless they are ``J xi`` of the twist."""
        return self._twists.fromlist, self._qdots.append

    def final_pose(self, pose: Sequence[float]) -> None:
        """The true pose at ``t_K``, after the last step."""
        self._final_pose = [float(v) for v in pose]

    def _reference_samples(self, reference: Reference, t: Array, recorded: Array) -> Array:
        """``(K+1, 6)``: the samples at ``t_0..t_K``, those the law used (``recorded``) and
        the others (``t_K`` at least) from ``reference``."""
        n = self.n_steps
        out = np.empty((n + 1, REFERENCE_FIELDS))
        out[:n] = recorded
        for k in [*self._unreported, n]:
            s = reference(float(t[k]))
            out[k] = (s.r[0], s.r[1], s.rdot[0], s.rdot[1], s.phi, s.phidot)
        return out

    def result(self, robot: Robot, controller: GuidanceLaw, reference: Reference, dt: float,
               meta: dict[str, Any], signals: dict[str, Array]) -> SimResult:
        """Convert the series, form the errors and build the :class:`SimResult`
        (``reference`` samples the instants the law did not report)."""
        n, m, N = self.n_steps, self.n_tasks, self.n_wheels
        rows = _floats(self._rows)
        if rows.size != n * self.row_size or self._final_pose is None:
            raise ValueError(f"Recorder: {rows.size // self.row_size} steps recorded, {n} "
                             "expected")
        rows = rows.reshape(n, self.row_size)
        N3, m3 = 3 + N, 3 + N + m
        pose = np.empty((n + 1, 3))
        pose[:n] = rows[:, 0:3]
        pose[n] = self._final_pose
        cmd = rows[:, 3:N3].copy()
        w = rows[:, N3:m3].copy()
        c = rows[:, m3:m3 + m].copy()
        saturated = rows[:, m3 + m] != 0.0
        solve_time = rows[:, m3 + m + 1].copy()
        if self._twists:
            twist = _floats(self._twists).reshape(n, 3)
        else:  # the rigid-body projection J^+ qdot_cmd, summed as the plant summed it
            twist = np.ascontiguousarray(twists(robot.J_pinv, cmd.T).T)
        if len(self._qdots) == n:
            qdot = np.array(self._qdots, dtype=float).reshape(n, N)
        else:
            qdot = twist @ robot.J.T
        t = np.arange(n + 1, dtype=float) * dt
        ref = self._reference_samples(reference, t, rows[:, m3 + m + 2:])
        ref_r = ref[:, 0:2].copy()
        ref_phi = ref[:, 4].copy()
        e = ref_r - pose[:, :2]
        e_phi = wrap_angles(ref_phi - pose[:, 2])
        full_meta = run_meta(robot, controller, dt, controller.describe())
        full_meta.update(meta)
        return SimResult(
            t=t, pose=pose, ref_r=ref_r, ref_rdot=ref[:, 2:4].copy(), ref_phi=ref_phi,
            ref_phidot=ref[:, 5].copy(), e_r=np.hypot(e[:, 0], e[:, 1]), e_phi=e_phi,
            qdot_cmd=cmd, qdot=qdot, twist=twist, weights=w, capacities=c,
            saturated=saturated, solve_time=solve_time,
            qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
            fallbacks=int(controller.fallbacks), meta=full_meta, signals=signals,
        )


def run_meta(robot: Robot, controller: GuidanceLaw, dt: float,
             options: dict[str, Any]) -> dict[str, Any]:
    """The ``meta`` every run's result starts with: robot, controller, priority, ``dt`` [s]
    and the controller's ``options``."""
    return {
        "robot": robot.name,
        "robot_source": robot.source,
        "controller": controller.name,
        "priority": controller.priority if controller.uses_priority else "none",
        "dt": dt,
        "controller_options": jsonable(options),
    }


def _floats(values: array[float]) -> Array:
    """A buffer of C doubles as a float64 array (a view: the buffer is not grown again)."""
    return np.frombuffer(values, dtype=float)
