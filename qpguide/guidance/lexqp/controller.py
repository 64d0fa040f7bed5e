"""``"lexqp"``: lexicographic (strict-priority) QP guidance in twist space.

The decision variable is the body twist ``xi = [vx, vy, w]`` (so ``qdot = J xi``
stays in ``range(J)``), under the limits of :mod:`qpguide.limits`. With the
desired velocities of eqs. (23)-(24), position priority::

    level 1:  min |[vx, vy] - R(phi)' (rdot_d + Kr e_r)|^2
    level 2:  min (w - (phidot_d + Kphi e_phi))^2    keeping level 1's optimal [vx, vy]

heading priority the other way round. The problem, its decoupled form and how
it is solved: :mod:`qpguide.guidance.lexqp.backend` and ``docs/method.md``,
sections 7 and 8 (weights). An admissible unsaturated twist is returned without
calling a solver; a solver's command meets the bound exactly after
:func:`~qpguide.limits.limit_command`. On a solver failure the step uses
``"exact"``, counted in ``fallbacks``, with one
:class:`~qpguide.errors.SolverFallbackWarning` per run.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import SolverError, SolverFallbackWarning
from qpguide.guidance.base import TaskGuidance, solver_settings
from qpguide.guidance.exact import ExactGuidance
from qpguide.guidance.lexqp.backend import check_max_iter
from qpguide.guidance.lexqp.solvers import DAQP_HIERARCHICAL, DEFAULT_SOLVER, make_backend
from qpguide.guidance.workspace import translation_norm
from qpguide.limits import (
    CommandHistory,
    WheelSpeedLimit,
    acceleration_limit,
    limit_command,
    traction_model,
)
from qpguide.references import Reference
from qpguide.robot.model import Robot

__all__ = ["LexQPGuidance", "LEVEL_NAMES", "LEVEL_IDLE"]

Array = NDArray[np.float64]

LEVEL_NAMES: dict[str, tuple[str, str]] = {
    "position": ("rdot_d + Kr e_r", "phidot_d + Kphi e_phi"),
    "heading": ("phidot_d + Kphi e_phi", "rdot_d + Kr e_r"),
}
"""The two levels, highest priority first: the order of ``weights``."""

_NAN2 = (math.nan, math.nan)

LEVEL_IDLE = 1e-6
"""Desired velocity of a level, ``||J_n d||_inf`` [fraction of the wheel limit], below
which its weight is NaN: the solver's accuracy on level 1."""


class LexQPGuidance(TaskGuidance):
    """Two-level lexicographic QP on the body twist; see the module docstring.

    Parameters
    ----------
    robot, priority, kr, kphi
        As for every controller (:class:`~qpguide.guidance.base.GuidanceLaw`).
    solver : str, optional
        ``"osqp"``, ``"daqp-hierarchical"`` or ``"qpsolvers:NAME"``
        (:mod:`qpguide.guidance.lexqp.solvers`); default ``"osqp"``, with
        ``traction`` ``"daqp-hierarchical"`` (the traction rows make level 1
        degenerate, where OSQP's ADMM can hit its iteration limit).
    a_max : float, (N,) array_like or "traction", optional
        Wheel acceleration limit [rad/s^2] over the time since the previous
        command (:func:`~qpguide.limits.acceleration_limit`).
    traction : bool
        Add the ground-force rows ``|f_h| <= mu N_h`` of
        :class:`~qpguide.limits.TractionModel` (needs ``[dynamics]``).
    max_iter : int, optional
        Iteration limit of the solver (its default when ``None``).
    solver_options : dict, optional
        Settings of the solver, overriding the backend's own (OSQP settings,
        ``qpsolvers`` keyword arguments, or DAQP settings).
    decoupled : bool
        Each level chooses only its own task's part of the twist, the other
        held (``docs/method.md`` section 7), solved exactly in closed form
        whatever ``solver`` says. ``False`` (default): level 1 chooses the
        whole twist.

    Attributes
    ----------
    weights : (2,) tuple of float
        Achieved fraction ``clip(<a, d> / |d|^2, 0, 1)`` of each level's desired
        velocity ``d`` (order of :data:`LEVEL_NAMES`); NaN below :data:`LEVEL_IDLE`.
    saturated : bool
        The unsaturated twist (with ``decoupled``: or its level-1 part, the
        other held) violated a limit, so the QP (or the fallback) ran.
    constraint_rows : (M, 3) array
        The constraint rows on the twist given to the solver: ``J`` with
        row ``j`` divided by ``qdot_max_j``, then (with ``traction``) the
        unit traction rows of :meth:`~qpguide.limits.TractionModel.twist_rows`.
    high_priority : tuple of int
        The twist components of the high-priority task (level 1): ``(0,
        1)`` for position priority, ``(2,)`` for heading priority.
    """

    name = "lexqp"

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, solver: str | None = None,
                 a_max: float | ArrayLike | str | None = None, traction: bool = False,
                 max_iter: int | None = None,
                 solver_options: dict[str, Any] | None = None, decoupled: bool = False) -> None:
        super().__init__(robot, priority, kr, kphi)
        n = robot.n_wheels
        qmax = np.array(robot.qdot_max, dtype=float)
        self.speed_limit = WheelSpeedLimit(qmax)
        self.accel_limit = acceleration_limit(a_max, robot)
        self.traction = validate.boolean("traction", traction)
        self.traction_model = traction_model(robot) if self.traction else None
        self.decoupled = validate.boolean("decoupled", decoupled)
        self.history = CommandHistory(n)
        """The previous command and its time (the acceleration limit's reference)."""
        self.solver_option = solver
        """The ``solver`` option as given (``None``: the default for the constraints)."""
        if solver is None:
            solver = DAQP_HIERARCHICAL if self.traction else DEFAULT_SOLVER
        self.solver = solver
        self.max_iter = check_max_iter(max_iter)
        """The ``max_iter`` option, validated (an ``int``, or ``None``)."""
        self.solver_options = solver_settings(solver_options)
        self._qmax_arr = qmax
        self._J = np.array(robot.J, dtype=float)
        rows = self._J / qmax[:, None]
        if self.traction_model is not None:
            traction_rows, self._traction_norm = self.traction_model.twist_rows(self._J)
            rows = np.vstack([rows, traction_rows])
        self.constraint_rows: Array = rows
        self.high_priority: tuple[int, ...] = (0, 1) if self._position_first else (2,)
        lo, hi = self.speed_limit.box()
        self._lo_n, self._hi_n = lo / qmax, hi / qmax
        self._new_backend()
        self._exact = ExactGuidance(robot, priority, kr, kphi)
        self.task_names = LEVEL_NAMES[priority]
        self._init_run_state()

    def _init_run_state(self) -> None:
        self.weights = _NAN2
        self.capacities = _NAN2
        self.history.reset(self.run_period)
        self._xi_prev = np.zeros(3)
        self._elapsed = 0.0
        self._warned = False

    def _new_backend(self) -> None:
        """A fresh solver workspace (also validates ``solver``, ``max_iter``, the options)."""
        self._backend = make_backend(self.solver, self.constraint_rows, self.high_priority,
                                     self.max_iter, self.solver_options)
        self._backend_used = False

    def reset(self) -> None:
        super().reset()
        self._init_run_state()
        self._exact.reset()
        # A fresh workspace: warm starts and OSQP's adapted rho must not leak into the next
        # run, so that a rerun reproduces a run bit for bit. One that never solved is fresh.
        if self._backend_used:
            self._new_backend()

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        acc = self.accel_limit
        d.update(solver=self.solver_option, a_max=None if acc is None else acc.describe(),
                 traction=self.traction,
                 max_iter=self.max_iter, solver_options=dict(self.solver_options),
                 decoupled=self.decoupled)
        return d

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        pffx, pffy, pfbx, pfby, wff, wfb, _, _ = self.task_terms(t, pose, reference)
        dx, dy, dw = pffx + pfbx, pffy + pfby, wff + wfb
        # The unsaturated twist, eq. (26), computed exactly as it would be returned.
        q = [a * dx + b * dy + c * dw for a, b, c in self._J_rows]
        if not math.isfinite(sum(q)):  # finite inputs, but the desired twist overflows
            raise self._non_finite_command()
        rate_limited = self.accel_limit is not None or self.traction_model is not None
        anchor = self._xi_prev if rate_limited else _ZERO3
        fits: Callable[[Sequence[float]], bool]
        if not rate_limited:
            lo, hi = self._lo_n, self._hi_n
            fits = self._fits
        else:
            self._elapsed = self.history.elapsed(t, "lexqp")
            blo, bhi = self.speed_limit.box()  # intersected with the acceleration box
            if self.accel_limit is not None:
                alo, ahi = self.accel_limit.box(self.history.qdot_prev, self._elapsed)
                blo, bhi = np.maximum(blo, alo), np.minimum(bhi, ahi)
            lo, hi = blo / self._qmax_arr, bhi / self._qmax_arr
            if self.traction_model is not None:
                tb = self.traction_model.change_bounds(self.history.qdot_prev, self._elapsed,
                                                       self._traction_norm)
                lo = np.concatenate([lo, np.full(tb.size, -math.inf)])
                hi = np.concatenate([hi, tb])
            fits = functools.partial(self._fits_rate_limited, blo=blo, bhi=bhi)
        admissible = fits(q)
        if admissible and self.decoupled:  # level 1 must meet its part, the rest held
            admissible = fits(self._held_level1((dx, dy, dw), anchor))
        if admissible:
            self.saturated = False
            self._set_weights((dx, dy, dw), (dx, dy, dw))
            qdot = np.array(q)
            if rate_limited:
                self._remember(qdot, np.array([dx, dy, dw]), t)
            return qdot
        self.saturated = True
        xi: Array | None
        self._backend_used = True
        try:
            solve = self._backend.solve_decoupled if self.decoupled else self._backend.solve
            xi = solve(np.array([dx, dy, dw]), lo, hi, anchor)
            qdot = self._J @ xi
        except SolverError as exc:
            xi = None
            qdot = self._fall_back(t, pose, reference, exc)
        # Solver output meets the bound to its tolerance (exact's to rounding): make it exact,
        # and hold the change within the rate limits.
        limited = limit_command(qdot, self._qmax_arr, self.history.qdot_prev, self._elapsed,
                                self.accel_limit, self.traction_model)
        if limited is not qdot:
            qdot, xi = limited, None
        if xi is None:
            xi = self.robot.J_pinv @ qdot
        self._set_weights(xi.tolist(), (dx, dy, dw))
        self._remember(qdot, xi, t)
        return qdot

    def _fits(self, q: Sequence[float]) -> bool:
        """``|q_j| <= qdot_max_j`` on every wheel."""
        for v, m in zip(q, self._qmax):  # noqa: B905 - both have N entries; strict= costs
            if not -m <= v <= m:
                return False
        return True

    def _fits_rate_limited(self, q: Sequence[float], blo: Array, bhi: Array) -> bool:
        """``q`` in the speed/acceleration box ``[blo, bhi]`` and within the traction rows."""
        ok = all(l_ <= v <= h_ for v, l_, h_ in zip(q, blo.tolist(), bhi.tolist(), strict=True))
        if ok and self.traction_model is not None:
            G, h = self.traction_model.rows()
            ok = bool(np.all(G @ (np.array(q) - self.history.qdot_prev) <= h * self._elapsed))
        return ok

    def _held_level1(self, d: Sequence[float], anchor: Array) -> list[float]:
        """Wheel speeds of level 1's desired part with the other part held at ``anchor``'s."""
        if self._position_first:
            x, y, w = d[0], d[1], float(anchor[2])
        else:
            x, y, w = float(anchor[0]), float(anchor[1]), d[2]
        return [a * x + b * y + c * w for a, b, c in self._J_rows]

    def _fall_back(self, t: float, pose: Sequence[float], reference: Reference,
                   exc: SolverError) -> Array:
        self.fallbacks += 1
        if not self._warned:
            self._warned = True
            warnings.warn(
                f"lexqp: solver {self.solver!r} failed at t = {t} s ({exc}); this step and "
                "any further failure of this run use the closed-form 'exact' law, counted in "
                "'fallbacks'. Raise max_iter or choose another solver if this recurs",
                SolverFallbackWarning, stacklevel=4)  # + the common command path
        return np.asarray(self._exact.command(t, pose, reference), dtype=float)

    def _set_weights(self, xi: Sequence[float], d: Sequence[float]) -> None:
        """The weights: ``clip(<a, d> / |d|^2, 0, 1)`` per level, NaN below :data:`LEVEL_IDLE`."""
        fv = fw = math.nan
        if translation_norm(self._ws, self._n, d[0], d[1]) >= LEVEL_IDLE:
            fv = min(max((xi[0] * d[0] + xi[1] * d[1]) / (d[0] * d[0] + d[1] * d[1]), 0.0), 1.0)
        if abs(d[2]) * self._ja_inf >= LEVEL_IDLE:
            fw = min(max(xi[2] / d[2], 0.0), 1.0)
        self.weights = (fv, fw) if self._position_first else (fw, fv)

    def _remember(self, qdot: Array, xi: Array, t: float) -> None:
        if self.accel_limit is not None or self.traction_model is not None:
            self.history.remember(qdot, t)
            self._xi_prev = xi


_ZERO3 = np.zeros(3)
