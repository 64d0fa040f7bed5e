"""The one recorder of a closed-loop run: collects the time series of a :class:`SimResult`.

The simulator writes each command through :meth:`Recorder.command` and each
state the plant reaches through :meth:`Recorder.state`, whatever the plant.
The result is assembled once, at the end, with the errors formed from the true
poses. The reference samples at the guidance instants are those the law used
(:attr:`~qpguide.guidance.base.GuidanceLaw.inputs`); only the instants it did
not report (the final one ``t_K``, every instant of a law that reports none,
such as the MPC) are sampled at the end.

Recording is part of the simulator's overhead per step, so it is cheap: a
command's wheel speeds are copied into a preallocated array, everything else
goes into flat lists (:meth:`Recorder.command_sinks`, :meth:`Recorder.state_sinks`),
converted to arrays once.
"""

from __future__ import annotations

import array
import itertools
import operator
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.base import GuidanceLaw
from qpguide.references import Reference, RefSample
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult
from qpguide.tasks import wrap_angles
from qpguide.util.jsonable import jsonable

__all__ = ["Recorder"]

Array = NDArray[np.float64]

Inputs = tuple[float, Sequence[float], RefSample] | None
"""``(t, pose, reference sample)`` a law reports (:attr:`GuidanceLaw.inputs`)."""

_first, _second, _third, _fourth = (operator.itemgetter(i) for i in range(4))


class Recorder:
    """The time series of a run of ``n_steps`` guidance steps.

    The loop records a step through the *sinks*, bound ``append`` and
    ``extend`` methods of flat lists: no Python call of the recorder's own,
    and nothing kept per step that the garbage collector would have to scan
    again and again (floats and flat lists, not a tuple per step).

    Parameters
    ----------
    n_steps : int
        ``K``, guidance steps.
    n_wheels : int
    n_tasks : int
        Length of the controller's ``weights`` and ``capacities``.
    pose0 : (3,) sequence
        Initial pose.

    The lists become arrays once, at the end, through :class:`array.array`
    (twice as fast as ``np.array`` of a list of floats).
    """

    def __init__(self, n_steps: int, n_wheels: int, n_tasks: int, pose0: Sequence[float]
                 ) -> None:
        self.n_steps = n_steps
        self.n_wheels = n_wheels
        self.n_tasks = n_tasks
        self._commands: list[float] = []
        self._weights: list[float] = []
        self._capacities: list[float] = []
        self._saturated: list[bool] = []
        self._solve_time: list[float] = []
        self._inputs: list[Inputs] = []
        self._poses: list[float] = [float(v) for v in pose0]
        self._twists: list[float] = []
        self._qdots: list[Sequence[float] | Array | None] = []

    def command_sinks(self) -> tuple[Callable[[Sequence[float]], None],
                                     Callable[[Sequence[float]], None],
                                     Callable[[Sequence[float]], None],
                                     Callable[[bool], None], Callable[[float], None],
                                     Callable[[Inputs], None]]:
        """Where the loop puts what the controller reports about each command.

        Returns
        -------
        command : callable
            Takes the command's ``N`` wheel speeds as floats (a copy: a law
            may return a buffer it reuses).
        weights, capacities : callable
            Take the law's ``weights`` and ``capacities`` (``n_tasks`` floats each).
        saturated, solve_time : callable
            Take ``saturated`` and the wall time of the ``command`` call [s].
        inputs : callable
            Takes the law's :attr:`~qpguide.guidance.base.GuidanceLaw.inputs`
            (the object itself, kept until the end).
        """
        return (self._commands.extend, self._weights.extend, self._capacities.extend,
                self._saturated.append,
                self._solve_time.append, self._inputs.append)

    def state_sinks(self) -> tuple[Callable[[Sequence[float]], None],
                                   Callable[[Sequence[float]], None],
                                   Callable[[Sequence[float] | Array | None], None]]:
        """Where the loop puts the true state at ``t_{k+1}`` after step ``k``.

        Returns
        -------
        pose, twist : callable
            Take the plant's pose and body twist (3 floats each).
        qdot : callable
            Takes its wheel speeds, kept until the end (so a plant gives a new
            array each step, as :class:`~qpguide.sim.plants.PlantRun` does),
            or ``None``: the wheels roll without slip on a rigid chassis, and
            their speeds are ``J xi`` of the recorded twist (formed once, at
            the end).
        """
        return self._poses.extend, self._twists.extend, self._qdots.append

    def _reference_samples(self, reference: Reference, inputs: Sequence[Inputs], t: Array
                           ) -> list[RefSample]:
        """The samples at ``t_0..t_K``: those the law used, the others from ``reference``.

        A step's ``inputs`` count when they are that step's (their time is
        ``t_k``; a law that took no sample on a step still reports its last one).
        """
        n = self.n_steps
        tk = t[:n]
        used: list[RefSample | None]
        try:  # the common case: the law reports its inputs on every step
            # map with itemgetter: several times faster than zip(*inputs) on long runs
            reported = cast("list[Any]", inputs)
            fresh = np.fromiter(map(_first, reported), float, n) == tk
            used = list(map(_third, reported))
        except TypeError:  # steps without inputs (None)
            fresh = np.array([inp is not None and inp[0] == s
                              for inp, s in zip(inputs, tk.tolist(), strict=True)], dtype=bool)
            used = [None if inp is None else inp[2] for inp in inputs]
        samples: list[RefSample]
        if fresh.all():
            samples = cast("list[RefSample]", used)
        else:
            samples = [s if ok and s is not None else reference(ti) for s, ok, ti
                       in zip(used, fresh.tolist(), tk.tolist(), strict=True)]
        samples.append(reference(float(t[n])))
        return samples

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
        if len(self._solve_time) != n or len(self._qdots) != n:
            raise ValueError(f"Recorder: {len(self._solve_time)} commands and "
                             f"{len(self._qdots)} states recorded, {n} steps expected")
        name = controller.name or type(controller).__name__
        w, c, cmd = _floats(self._weights), _floats(self._capacities), _floats(self._commands)
        if w.size != n * m or c.size != n * m:
            raise ValueError(f"{name}: weights and capacities must have {m} entries (one per "
                             "task) at every step")
        if cmd.size != n * N:
            raise ValueError(f"{name}: every command must have {N} wheel speeds (one per "
                             "wheel)")
        pose = _floats(self._poses).reshape(n + 1, 3)
        twist = _floats(self._twists).reshape(n, 3)
        qdots = self._qdots
        if qdots[0] is None or any(q is None for q in qdots):
            qdot = twist @ robot.J.T
        else:
            qdot = np.array(qdots, dtype=float).reshape(n, N)
        t = np.arange(n + 1, dtype=float) * dt
        samples = self._reference_samples(reference, self._inputs, t)
        chain = itertools.chain.from_iterable
        ref_r = np.fromiter(chain(map(_first, samples)), float, 2 * (n + 1)).reshape(n + 1, 2)
        ref_rdot = np.fromiter(chain(map(_second, samples)), float,
                               2 * (n + 1)).reshape(n + 1, 2)
        ref_phi = np.fromiter(map(_third, samples), float, n + 1)
        ref_phidot = np.fromiter(map(_fourth, samples), float, n + 1)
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
            t=t, pose=pose, ref_r=ref_r, ref_rdot=ref_rdot, ref_phi=ref_phi,
            ref_phidot=ref_phidot, e_r=np.hypot(e[:, 0], e[:, 1]), e_phi=e_phi,
            qdot_cmd=cmd.reshape(n, N), qdot=qdot, twist=twist, weights=w.reshape(n, m),
            capacities=c.reshape(n, m), saturated=np.array(self._saturated, dtype=bool),
            solve_time=_floats(self._solve_time),
            qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
            fallbacks=int(controller.fallbacks), meta=full_meta, signals=signals,
        )


def _floats(values: list[float]) -> Array:
    """A list of floats as a float64 array (through :class:`array.array`: a quarter of a
    microsecond per thousand values, half of ``np.array``'s time)."""
    return np.frombuffer(array.array("d", values), dtype=float)
