"""What every guidance law is, and the task decomposition they share.

A guidance law maps ``(t, pose, reference)`` to wheel speeds ``qdot`` (N,).
:class:`TaskGuidance` forms the paper's four tasks once per step, eqs.
(38)-(41) for position priority and (47)-(50) for heading priority::

    position: qdot_1 = J_l R' rdot_d, qdot_2 = J_l R' Kr e_r,
              qdot_3 = J_a phidot_d,  qdot_4 = J_a Kphi e_phi

and a closed-form law weights them in its per-run :attr:`TaskGuidance.kernel`
(``docs/guide/kernels.md``); ``docs/method.md``, "Weights", defines each law's weights.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import NonFiniteCommandError, NonFiniteInputError, OptionError
from qpguide.guidance.workspace import (
    ROW_CAPACITIES,
    ROW_Q,
    ROW_TASKS,
    ROW_WEIGHTS,
    task_rows,
    workspace,
)
from qpguide.references import Reference, RefSample
from qpguide.robot.model import Robot
from qpguide.tasks import HeadingTask, PositionTask, task_terms
from qpguide.util.jit import compiled

__all__ = ["GuidanceLaw", "TaskGuidance", "PRIORITIES", "TASK_NAMES", "solver_settings",
           "non_finite_command"]

PRIORITIES = ("position", "heading")

TASK_NAMES: dict[str, tuple[str, str, str, str]] = {
    "position": ("rdot_d", "Kr e_r", "phidot_d", "Kphi e_phi"),
    "heading": ("phidot_d", "Kphi e_phi", "rdot_d", "Kr e_r"),
}
"""Task lists in decreasing priority: eqs. (38)-(41) and (47)-(50)."""

_NAN4 = (math.nan, math.nan, math.nan, math.nan)

Terms = tuple[float, float, float, float, float, float, float, float]
"""What :meth:`TaskGuidance.task_terms` returns."""


class GuidanceLaw(ABC):
    """Base class of every controller of the registry.

    Parameters
    ----------
    robot : Robot
        A regular robot (Lemma 1).
    priority : {"position", "heading"}
        Which task has priority.
    kr : float or (2, 2) array_like
        Position gain ``Kr`` (scalar or symmetric positive definite) [1/s].
    kphi : float
        Heading gain ``Kphi`` [1/s].

    Attributes
    ----------
    name : str
        Registry name.
    uses_priority : bool
        False for laws whose output does not depend on ``priority`` (the
        baselines); studies then run them once.
    weights, capacities : tuple of float
        Of the last step, in the order of :attr:`task_names`; each weight in
        ``[0, 1]`` or NaN (``docs/method.md``, "Weights").
    saturated : bool
        Whether the last command was limited by the wheel bound.
    fallbacks : int
        Number of steps on which a solver failed and a fallback was used.
    run_period : float or None
        The period announced by :meth:`start_run` [s] (``None`` before).
    inputs : tuple or None
        ``(t, pose, reference(t))`` the last command used (:class:`TaskGuidance`
        on every command); ``None`` when a law does not report them (the
        simulator then samples the reference itself).
    """

    name: ClassVar[str] = ""
    uses_priority: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Route every law's own :meth:`command` through :func:`_checked_command`."""
        super().__init_subclass__(**kwargs)
        own = cls.__dict__.get("command")
        if own is not None and own not in _CHECKED:
            cls.command = _checked_command(own)  # type: ignore[method-assign]

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0) -> None:
        robot.require_regular()
        validate.choice("priority", priority, PRIORITIES)
        self.run_period: float | None = None
        self.robot = robot
        self.priority = priority
        self.position_task = PositionTask.with_gain(kr)
        self.heading_task = HeadingTask(kphi)  # validates kphi (refuses bools and strings)
        self.task_names: tuple[str, ...] = TASK_NAMES[priority]
        GuidanceLaw.reset(self)  # the reports; a subclass's reset needs its own attributes

    def reset(self) -> None:
        """Forget the state of a previous run (warm starts, counters); the period announced
        by the last :meth:`start_run` is kept."""
        self.weights: tuple[float, ...] = _NAN4
        self.capacities: tuple[float, ...] = _NAN4
        self.saturated = False
        self.fallbacks = 0
        self.inputs: tuple[float, Sequence[float], RefSample] | None = None

    def start_run(self, period: float | None = None) -> None:
        """Begin a run: :meth:`reset`, and announce the loop's period.

        Parameters
        ----------
        period : float, optional
            Time between two commands of this run [s] (``qpguide.simulate``
            passes its ``dt``): the first command's time step under an
            acceleration limit, and the MPC's horizon grid when it has no
            ``period`` of its own.

        Raises
        ------
        OptionError
            ``period`` is not finite and > 0, or contradicts the law's own.
        """
        if period is not None:
            period = validate.positive("period", period, "s")
        self._prepare_run(period)
        self.run_period = period
        self.reset()

    def _prepare_run(self, period: float | None) -> None:
        """Check or build what a run at the validated ``period`` needs, before :meth:`reset`."""
        return None

    @abstractmethod
    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        """Wheel-speed command ``qdot`` (N,) [rad/s] at time ``t`` [s].

        Parameters
        ----------
        t : float
            Time [s].
        pose : (3,) sequence of float
            ``(x, y, phi)`` [m, m, rad].
        reference : callable
            ``t -> RefSample``.

        Raises
        ------
        NonFiniteInputError
            If the pose or the reference sample holds NaN or infinity.
        """

    @classmethod
    def batched_options(cls) -> tuple[str, ...] | None:
        """``None`` if the law has no batched form, else the options a batch may set per
        run beyond ``kr`` and ``kphi``."""
        return None

    def batchable(self) -> bool:
        """Whether ``simulate_batch`` can run this law as it is configured."""
        return type(self).batched_options() is not None

    def describe(self) -> dict[str, Any]:
        """The registry name and every option, JSON-able (``kr`` as a nested 2x2 list):
        ``make_controller(name, robot, **options)`` rebuilds this law."""
        return {"name": self.name, "priority": self.priority, "kr": self.position_task.matrix,
                "kphi": self.heading_task.kphi}


_CHECKED: set[Any] = set()
"""The wrappers :func:`_checked_command` made (so none is wrapped twice)."""


def _checked_command(command: Any) -> Any:
    """``command`` that raises :class:`NonFiniteCommandError` instead of returning NaN/inf."""

    @functools.wraps(command)
    def checked(self: GuidanceLaw, t: float, pose: Sequence[float], reference: Reference
                ) -> NDArray[np.float64]:
        q = command(self, t, pose, reference)
        # One sum is finite iff every entry is (a sum that overflows deserves the error too).
        if not math.isfinite(sum(q.tolist() if isinstance(q, np.ndarray) else q)):
            raise _non_finite_output(self, t, pose, q)
        return q

    _CHECKED.add(checked)
    return checked


def _non_finite_output(law: GuidanceLaw, t: float, pose: Sequence[float], q: Any
                       ) -> NonFiniteCommandError:
    qmax = law.robot.qdot_max
    return NonFiniteCommandError(
        f"{law.name or type(law).__name__}: non-finite wheel-speed command "
        f"{np.asarray(q, dtype=float).tolist()} at t = {t}, pose = {tuple(pose)}, with wheel "
        f"limits qdot_max = {np.asarray(qmax).tolist()} rad/s and cond(J) = "
        f"{law.robot.analysis.condition_number:.3g}; the law's arithmetic overflowed: check "
        "the pose and the reference (far poses), the gains Kr/Kphi and the robot's radii and "
        "limits")


def _check_finite(t: float, pose: Sequence[float], ref: RefSample) -> None:
    # One sum is finite iff every term is (overflow aside, which deserves the error too).
    s = pose[0] + pose[1] + pose[2] + ref.r[0] + ref.r[1] + ref.rdot[0] + ref.rdot[1]
    s += ref.phi + ref.phidot + t
    if not math.isfinite(s):
        raise NonFiniteInputError(
            f"non-finite input at t = {t}: pose = {tuple(pose)}, reference = {tuple(ref)}; "
            "check the state estimate and the reference"
        )


def non_finite_command(t: float, pose: Sequence[float], ref: RefSample) -> NonFiniteInputError:
    """The error for a NaN or infinite command from finite (but extreme) inputs."""
    return NonFiniteInputError(
        f"non-finite command at t = {t}: pose = {tuple(pose)}, reference = {tuple(ref)}; the "
        "inputs are finite but the command overflows: check the state estimate and the "
        "reference")


def solver_settings(value: Any, name: str = "solver_options") -> dict[str, Any]:
    """Validate a solver-settings option, ``None`` (none) or a dict (else
    :class:`~qpguide.errors.OptionError`); returns a copy."""
    if value is not None and not isinstance(value, dict):
        raise OptionError(f"{name}: must be a dict, got {value!r}")
    return dict(value or {})


def first_capacity(c1: float) -> float:
    """Validate ``c_1`` of eq. (34), a fraction of the wheel-speed limit in ``(0, 1]``."""
    return validate.fraction("c1", c1, fix="c_1 is a fraction of the wheel-speed limit")


class TaskGuidance(GuidanceLaw):
    """A law that weights the paper's four tasks, built once per robot.

    Attributes
    ----------
    kernel : function or None
        The law's per-run arithmetic (:mod:`qpguide.guidance.workspace`), which
        :meth:`command` runs compiled and ``simulate_batch`` inlines; declaring
        it makes the law batchable. ``None`` for an optimiser.
    batch_options : tuple of str
        The options a batch may set per run beyond ``kr`` and ``kphi``.
    """

    kernel: ClassVar[Any] = None
    batch_options: ClassVar[tuple[str, ...]] = ()

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0) -> None:
        super().__init__(robot, priority, kr, kphi)
        qmax = np.asarray(robot.qdot_max, dtype=float)
        J = robot.J
        self._n = robot.n_wheels
        self._ws, self._ja_inf = workspace(np.asarray(J, dtype=float), qmax)
        self._J_rows = [(float(a), float(b), float(c)) for a, b, c in J]
        self._qmax = [float(q) for q in qmax]
        self._position_first = priority == "position"

    @classmethod
    def batched_options(cls) -> tuple[str, ...] | None:
        """:attr:`batch_options` if the class declares its own :attr:`kernel` (an inherited
        one may not match the command), else ``None``."""
        if "kernel" not in cls.__dict__ or cls.kernel is None:
            return None
        return cls.batch_options

    def task_terms(self, t: float, pose: Sequence[float], reference: Reference) -> Terms:
        """The four tasks as body-frame twist components, eqs. (23)-(24) and (38)-(41).

        Returns
        -------
        (pff_x, pff_y, pfb_x, pfb_y, wff, wfb, cos_phi, sin_phi)
            As :func:`~qpguide.tasks.task_terms` returns them.
        """
        if not math.isfinite(t):
            raise NonFiniteInputError(f"non-finite time t = {t}")
        ref = reference(t)
        _check_finite(t, pose, ref)
        self.inputs = (t, pose, ref)
        k11, k12, k22 = self.position_task.kr
        _, _, _, c, s, pffx, pffy, pfbx, pfby, wff, wfb = task_terms(
            pose[0], pose[1], pose[2], ref.r[0], ref.r[1], ref.rdot[0], ref.rdot[1], ref.phi,
            ref.phidot, k11, k12, k22, self.heading_task.kphi)
        return (pffx, pffy, pfbx, pfby, wff, wfb, c, s)

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        return self._law_command(self.task_terms(t, pose, reference))

    def _law_command(self, terms: Terms, refuse_overflow: bool = True) -> NDArray[np.float64]:
        """:attr:`kernel` of ``terms``, compiled; sets the reports and, with
        ``refuse_overflow``, raises :func:`non_finite_command` for a non-finite command."""
        law = type(self).kernel
        if law is None:
            raise NotImplementedError(f"{type(self).__name__} declares no kernel")
        pffx, pffy, pfbx, pfby, wff, wfb, _, _ = terms
        ws = self._ws
        c1 = getattr(self, "c1", 1.0)  # the capacity of a law that has one
        self.saturated, finite = compiled(law)(ws, self._n, self._ja_inf, self._position_first,
                                               c1, pffx, pffy, pfbx, pfby, wff, wfb)
        if refuse_overflow and not finite:
            raise self._non_finite_command()
        self.weights = tuple(ws[ROW_WEIGHTS, :4].tolist())
        self.capacities = tuple(ws[ROW_CAPACITIES, :4].tolist())
        return ws[ROW_Q, :self._n].copy()

    def task_vectors(self, terms: Terms) -> tuple[list[float], ...]:
        """``qdot_h / qdot_max`` of the four tasks of ``terms`` (:meth:`task_terms`), as
        lists of N floats, highest priority first
        (:func:`~qpguide.guidance.workspace.task_rows`)."""
        pffx, pffy, pfbx, pfby, wff, wfb, _, _ = terms
        ws = self._ws.copy()
        task_rows(ws, self._n, self._ja_inf, self._position_first, pffx, pffy, pfbx, pfby,
                  wff, wfb)
        return tuple(ws[ROW_TASKS + h, :self._n].tolist() for h in range(4))

    def _non_finite_command(self) -> NonFiniteInputError:
        """:func:`non_finite_command` for the inputs of the current command."""
        if self.inputs is None:
            return NonFiniteInputError("non-finite command")
        return non_finite_command(*self.inputs)
