"""The one recorder of a closed-loop run: collects the time series of a :class:`SimResult`.

The simulator writes what each command and each plant step produce through
the recorder's *sinks* (:meth:`Recorder.command_sinks`,
:meth:`Recorder.state_sinks`), whatever the plant. The result is assembled
once, at the end, with the errors formed from the true poses. The reference
samples at the guidance instants are those the law used
(:attr:`~qpguide.guidance.base.GuidanceLaw.inputs`); only the instants it did
not report (the final one ``t_K``, every instant of a law that reports none,
such as the MPC) are sampled at the end.

Recording is part of the simulator's overhead per step, so it is cheap: the
numbers go into :class:`array.array` buffers of C doubles at once, while
they are in the cache, and nothing a step produced outlives it. Kept as
Python floats and converted at the end, the same numbers cost three times
as much (the conversion walks objects scattered over the heap), and the
tuples kept (the law's inputs) woke the garbage collector, whose passes
over them cost as much again.
"""

from __future__ import annotations

import math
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

__all__ = ["Recorder", "REFERENCE_FIELDS", "NO_SAMPLE"]

Array = NDArray[np.float64]

REFERENCE_FIELDS = 6
"""Floats of a reference sample as the recorder keeps it: ``r``, ``rdot``, ``phi``, ``phidot``."""

NO_SAMPLE = [math.nan] * REFERENCE_FIELDS
"""What the loop records for an instant whose reference sample the law did not report."""


class Recorder:
    """The time series of a run of ``n_steps`` guidance steps.

    The loop records a step through the *sinks*: bound methods of
    :class:`array.array` buffers (and of one list, of the saturation flags),
    called directly, with no Python call of the recorder's own.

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
        self.n_steps = n_steps
        self.n_wheels = n_wheels
        self.n_tasks = n_tasks
        self._commands = array("d")
        self._weights = array("d")
        self._capacities = array("d")
        self._saturated: list[bool] = []
        self._solve_time = array("d")
        self._reference = array("d")
        self._unreported: list[int] = []
        self._poses = array("d", [float(v) for v in pose0])
        self._twists = array("d")
        self._qdots: list[Sequence[float] | Array] = []

    def command_sinks(self) -> tuple[Callable[[bytes], None], Callable[[list[Any]], None],
                                     Callable[[list[float]], None],
                                     Callable[[list[float]], None],
                                     Callable[[bool], None], Callable[[float], None],
                                     Callable[[list[float]], None], Callable[[int], None]]:
        """Where the loop puts what the controller reports about each command.

        Returns
        -------
        command_bytes : callable
            Takes the command's ``N`` wheel speeds as the bytes of float64
            values (``q.tobytes()`` of a float64 array: a copy, so a law may
            reuse its buffer).
        command_list : callable
            Takes them as a list of numbers (a command that is not a float64 array).
        weights, capacities : callable
            Take lists of the law's ``weights`` and ``capacities`` (``n_tasks`` floats).
        saturated, solve_time : callable
            Take ``saturated`` and the wall time of the ``command`` call [s].
        reference : callable
            Takes the law's reference sample at ``t_k`` as the list
            ``[x_d, y_d, xdot_d, ydot_d, phi_d, phidot_d]``
            (:data:`REFERENCE_FIELDS` floats; NaN where the law reported none).
        unreported : callable
            Takes ``k`` when the law did not report its sample of ``t_k``
            (the recorder then samples the reference there, at the end).
        """
        return (self._commands.frombytes, self._commands.fromlist, self._weights.fromlist,
                self._capacities.fromlist, self._saturated.append, self._solve_time.append,
                self._reference.fromlist, self._unreported.append)

    def state_sinks(self) -> tuple[Callable[[list[float]], None],
                                   Callable[[list[float]], None],
                                   Callable[[Sequence[float] | Array], None]]:
        """Where the loop puts the true state at ``t_{k+1}`` after step ``k``.

        Returns
        -------
        pose, twist : callable
            Take lists of the plant's pose and body twist (3 floats each); the
            twist only from a plant whose twist is not the rigid-body
            projection of the command (:attr:`~qpguide.sim.plants.base.PlantRun.rigid_twist`).
        qdot : callable
            Takes its wheel speeds, kept until the end (so a plant gives a new
            array each step, as :class:`~qpguide.sim.plants.PlantRun` does),
            only from a plant that reports them (``qdot`` not ``None``): the
            others roll without slip on a rigid chassis, and their speeds are
            ``J xi`` of the recorded twist (formed once, at the end).
        """
        return self._poses.fromlist, self._twists.fromlist, self._qdots.append

    def _reference_samples(self, reference: Reference, t: Array) -> Array:
        """``(K+1, 6)``: the samples at ``t_0..t_K``, those the law used and the others
        (``t_K`` at least) from ``reference``."""
        n = self.n_steps
        out = np.empty((n + 1, REFERENCE_FIELDS))
        out[:n] = np.frombuffer(self._reference, dtype=float).reshape(n, REFERENCE_FIELDS)
        for k in [*self._unreported, n]:
            s = reference(float(t[k]))
            out[k] = (s.r[0], s.r[1], s.rdot[0], s.rdot[1], s.phi, s.phidot)
        return out

    def result(self, robot: Robot, controller: GuidanceLaw, reference: Reference, dt: float,
               meta: dict[str, Any], signals: dict[str, Array]) -> SimResult:
        """Convert the series, form the errors and build the :class:`SimResult`.

        Parameters
        ----------
        reference : callable
            The run's reference: it samples the instants the law did not
            report, ``t_K`` at least.
        """
        n, m, N = self.n_steps, self.n_tasks, self.n_wheels
        if len(self._solve_time) != n or len(self._poses) != 3 * (n + 1):
            raise ValueError(f"Recorder: {len(self._solve_time)} commands and "
                             f"{len(self._poses) // 3 - 1} states recorded, {n} steps expected")
        name = controller.name or type(controller).__name__
        w, c = _floats(self._weights), _floats(self._capacities)
        cmd = _floats(self._commands)
        if w.size != n * m or c.size != n * m:
            raise ValueError(f"{name}: weights and capacities must have {m} entries (one per "
                             "task) at every step")
        if cmd.size != n * N:
            raise ValueError(f"{name}: every command must have {N} wheel speeds (one per "
                             "wheel)")
        cmd = cmd.reshape(n, N)
        pose = _floats(self._poses).reshape(n + 1, 3)
        if self._twists:
            twist = _floats(self._twists).reshape(n, 3)
        else:  # the rigid-body projection J^+ qdot_cmd, summed as the plant summed it
            twist = np.ascontiguousarray(twists(robot.J_pinv, cmd.T).T)
        if self._qdots:
            qdot = np.array(self._qdots, dtype=float).reshape(n, N)
        else:
            qdot = twist @ robot.J.T
        t = np.arange(n + 1, dtype=float) * dt
        ref = self._reference_samples(reference, t)
        ref_r = ref[:, 0:2].copy()
        ref_phi = ref[:, 4].copy()
        e = ref_r - pose[:, :2]
        e_phi = wrap_angles(ref_phi - pose[:, 2])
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
            t=t, pose=pose, ref_r=ref_r, ref_rdot=ref[:, 2:4].copy(), ref_phi=ref_phi,
            ref_phidot=ref[:, 5].copy(), e_r=np.hypot(e[:, 0], e[:, 1]), e_phi=e_phi,
            qdot_cmd=cmd, qdot=qdot, twist=twist, weights=w.reshape(n, m),
            capacities=c.reshape(n, m), saturated=np.array(self._saturated, dtype=bool),
            solve_time=_floats(self._solve_time),
            qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
            fallbacks=int(controller.fallbacks), meta=full_meta, signals=signals,
        )


def _floats(values: array[float]) -> Array:
    """A buffer of C doubles as a float64 array (a view: the buffer is not grown again)."""
    return np.frombuffer(values, dtype=float)
