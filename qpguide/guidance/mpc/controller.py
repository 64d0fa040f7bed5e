"""``"mpc"``: priority-aware model predictive guidance.

Every step solves the MPC of :mod:`.problem`, applies the first twist and keeps the plan;
a failed or late solve falls back to the previous plan at the current time, else to the
``"exact"`` controller (counted in ``fallbacks``, the first of a run warned about). The
command is projected onto the bounds (:func:`qpguide.limits.limit_command`). The first
prediction interval is the guidance period: without ``period`` the MPC takes the loop's
(:meth:`~qpguide.guidance.base.GuidanceLaw.start_run`); with one it refuses another.
Weights and capacities are NaN (``docs/method.md``, "Weights").
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import (
    NonFiniteInputError,
    OptionError,
    QpguideError,
    SizeLimitError,
    SolverError,
    SolverFallbackWarning,
)
from qpguide.guidance.base import GuidanceLaw, non_finite_command, solver_settings
from qpguide.guidance.exact import ExactGuidance
from qpguide.guidance.mpc.plan import Plan, PlanSolver, SolveRequest
from qpguide.guidance.mpc.problem import MPCProblem, Preview
from qpguide.limits import CommandHistory, acceleration_limit, limit_command, traction_model
from qpguide.references import Reference
from qpguide.robot.model import Robot

__all__ = ["MPCGuidance", "VARIANTS", "PRIORITY_MODES", "SOLVERS", "AT_BOUND", "MAX_HORIZON"]

MAX_HORIZON = 1000
"""Most prediction steps ``horizon`` the MPC accepts (its QP has ``6 H`` variables; at 1000
steps setup takes seconds and every solve milliseconds). The default is 20."""

Array = NDArray[np.float64]

VARIANTS = ("ltv", "nonlinear")
PRIORITY_MODES = ("weighted", "lexicographic")
SOLVERS: dict[str, tuple[str, ...]] = {"ltv": ("osqp", "daqp"),
                                       "nonlinear": ("sqpmethod", "ipopt")}
"""Solvers of each variant; the first is the default."""

AT_BOUND = 1.0 - 1e-4
"""A command using this fraction of a wheel's limit counts as saturated (solver tolerance)."""


class MPCGuidance(GuidanceLaw):
    """Model predictive guidance with strict or weighted task priorities.

    Parameters
    ----------
    robot, priority, kr, kphi
        As for every controller (:class:`~qpguide.guidance.base.GuidanceLaw`);
        ``kr``, ``kphi`` set the task costs (:mod:`.problem`).
    horizon, step : int, float
        ``H >= 1`` prediction steps of ``h`` [s] after the first (the default
        looks about 2 s ahead, re-solved at every guidance step).
    variant : {"ltv", "nonlinear"}
        Linear time-varying MPC (fast), or the multiple-shooting NLP in CasADi.
    priority_mode : {"weighted", "lexicographic"}
        Weighted costs (``priority_weight : 1``), or high-priority cost first
        and the low-priority one subject to it (``lexicographic_tol``).
    solver : str, optional
        ``"ltv"``: ``"osqp"`` (default: the sparse QP's exact optimum, by
        the active-set shortcut or OSQP refined) or ``"daqp"`` (the QP
        condensed onto the twists on DAQP, :mod:`.ltv.condensed`: the same
        optimum to DAQP's tolerances; faster at short horizons).
        ``"nonlinear"``: ``"sqpmethod"`` (SQP with OSQP, default) or ``"ipopt"``.
    a_max : float, (N,) array_like or "traction", optional
        Wheel acceleration limits [rad/s^2] (:mod:`qpguide.limits`; ``None``: none);
        ``"traction"``: :func:`~qpguide.limits.traction_acceleration_limit`'s.
    traction : bool
        Keep every step's ground forces within ``mu`` times the normal loads
        (:class:`~qpguide.limits.TractionModel`; needs the robot's ``[dynamics]``).
    time_budget : float, optional
        Wall time allowed per solve [s] (``None``: no budget); a slower solve
        is discarded and counted as a fallback.
    priority_weight, rate_weight : float
        Weighted mode: the high-priority cost's weight; the input-rate
        regularisation's weight (>= 0).
    lexicographic_tol : float
        Lexicographic mode: the high-priority cost may exceed its optimum by
        this fraction (plus ``1e-9``).
    period : float, optional
        Guidance period [s], the first prediction interval. Default: the
        loop's, announced by :meth:`start_run` (module docstring).
    solver_options : dict, optional
        The backend's options: OSQP settings (``"ltv"``), DAQP settings
        (``solver="daqp"``) or CasADi ``nlpsol`` options (``"nonlinear"``).
    codegen : bool
        Nonlinear MPC only: compile C code of the NLP functions at first use,
        cached in the user cache directory (:mod:`.codegen`).
    decoupled : bool
        LTV MPC only: a task's part of every stage's twist may only be what
        that task alone asks (eqs. (23), (24)), scaled by a factor in ``[0,
        1]``: the yaw rate always, the body velocity under heading priority
        (``docs/method.md`` section 7). A task with zero error and a reference
        at rest is not moved.
    """

    name = "mpc"

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, horizon: int = 20, step: float = 0.1, variant: str = "ltv",
                 priority_mode: str = "weighted", solver: str | None = None,
                 a_max: float | ArrayLike | str | None = None, traction: bool = False,
                 time_budget: float | None = None,
                 priority_weight: float = 1000.0, rate_weight: float = 1e-3,
                 lexicographic_tol: float = 1e-3, period: float | None = None,
                 solver_options: dict[str, Any] | None = None, codegen: bool = False,
                 decoupled: bool = False) -> None:
        super().__init__(robot, priority, kr, kphi)
        self.horizon = validate.integer("horizon", horizon, minimum=1,
                                        fix="the number of prediction steps")
        if self.horizon > MAX_HORIZON:
            raise SizeLimitError(f"horizon: {self.horizon} prediction steps exceed MAX_HORIZON = "
                                 f"{MAX_HORIZON}; use fewer steps and a longer 'step'")
        self.step = validate.positive("step", step, "s")
        self.variant = validate.choice("variant", variant, VARIANTS)
        self.priority_mode = validate.choice("priority_mode", priority_mode, PRIORITY_MODES)
        solver = SOLVERS[variant][0] if solver is None else solver
        if solver not in SOLVERS[variant]:
            raise OptionError(f"solver: {solver!r} is not a solver of variant {variant!r}; "
                              f"use one of {', '.join(SOLVERS[variant])}")
        if solver == "daqp" and self.priority_mode != "weighted":
            raise OptionError("solver: 'daqp' (the condensed QP) solves the weighted mode only: "
                              "its stage 1 of the lexicographic mode weighs the other costs by "
                              "1e-6, below DAQP's tolerances; use solver='osqp' or "
                              "priority_mode='weighted'")
        self.solver = solver
        self.accel_limit = acceleration_limit(a_max, robot)
        self.traction = validate.boolean("traction", traction)
        self.traction_model = traction_model(robot) if self.traction else None
        self.time_budget = (None if time_budget is None
                            else validate.positive("time_budget", time_budget, "s"))
        self.priority_weight = validate.positive("priority_weight", priority_weight)
        self.rate_weight = validate.nonnegative("rate_weight", rate_weight)
        self.lexicographic_tol = validate.positive("lexicographic_tol", lexicographic_tol)
        self.period_option = None if period is None else validate.positive("period", period,
                                                                           "s")
        """The ``period`` option as given (``None``: the loop's)."""
        self.solver_options = solver_settings(solver_options)
        if validate.boolean("codegen", codegen) and variant != "nonlinear":
            raise OptionError("codegen: only the 'nonlinear' variant generates code; "
                              "drop codegen=True or set variant='nonlinear'")
        self.codegen = bool(codegen)
        if validate.boolean("decoupled", decoupled) and variant != "ltv":
            raise OptionError("decoupled: only the 'ltv' variant has the decoupled rows (they "
                              "are linear along its nominal trajectory); drop decoupled=True "
                              "or set variant='ltv'")
        self.decoupled = bool(decoupled)
        self.period: float | None = None
        """The guidance period the problem is built for [s] (``None`` until known)."""
        self.problem: MPCProblem | None = None
        self.backend: PlanSolver | None = None
        self._backend_used = False
        self.history = CommandHistory(robot.n_wheels)
        self._exact: GuidanceLaw | None = None
        self.last_plan: Plan | None = None
        """The plan of the last successful solve (of this run)."""
        if self.period_option is not None:
            self._build(self.period_option)
        self._reset_run()

    def _build(self, period: float) -> None:
        """Build the problem and the solver for the guidance period ``period`` [s]."""
        self.period = period
        self.problem = MPCProblem(self.robot, self.horizon, self.step, period,
                                  self.position_task, self.heading_task, self.priority,
                                  self.priority_weight, self.rate_weight, self.accel_limit,
                                  self.traction_model, self.decoupled)
        try:
            if self.variant == "ltv":
                from qpguide.guidance.mpc.ltv import LTVSolver

                self.backend = LTVSolver(self.problem, self.priority_mode, self.lexicographic_tol,
                                         self.solver_options, qp=self.solver)
            else:
                from qpguide.guidance.mpc.nonlinear import NonlinearSolver

                self.backend = NonlinearSolver(self.problem, self.priority_mode,
                                               self.lexicographic_tol, self.solver,
                                               self.solver_options, codegen=self.codegen)
        except QpguideError:
            raise
        except Exception as exc:  # the solver's own setup error (e.g. OSQPException)
            raise SolverError(
                f"mpc: setting up solver {self.solver!r} (variant {self.variant!r}) failed: "
                f"{type(exc).__name__}: {exc}; the robot's J / qdot_max may be too "
                f"ill-conditioned (cond(J) = {self.robot.analysis.condition_number:.3g}) or the "
                "options extreme (horizon, step, weights)", status=type(exc).__name__) from exc
        self._backend_used = False

    def _reset_run(self) -> None:
        self.last_plan = None
        self._t_plan = 0.0
        self.history.reset(self.period)
        self._warned = False

    def _prepare_run(self, period: float | None) -> None:
        """``period`` [s] builds the problem if the MPC was built without one; raises
        :class:`~qpguide.errors.OptionError` if it differs from the ``period`` option."""
        if period is None:
            return
        if self.period_option is not None:
            if abs(period - self.period_option) > 1e-9 * self.period_option:
                raise OptionError(
                    f"mpc: built with period = {self.period_option} s, but the loop runs "
                    f"every {period} s; build it with period={period}, or without a period to "
                    "take the loop's")
        elif period != self.period:
            self._build(period)

    def reset(self) -> None:
        super().reset()
        # A backend that never solved is as fresh as a reset would make it.
        if self.backend is not None and self._backend_used:
            self.backend.reset()
            self._backend_used = False
        if self._exact is not None:
            self._exact.reset()
        self._reset_run()

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(horizon=self.horizon, step=self.step, variant=self.variant,
                 priority_mode=self.priority_mode, solver=self.solver,
                 a_max=None if self.accel_limit is None else self.accel_limit.describe(),
                 traction=self.traction,
                 time_budget=self.time_budget, priority_weight=self.priority_weight,
                 rate_weight=self.rate_weight, lexicographic_tol=self.lexicographic_tol,
                 period=self.period_option, solver_options=dict(self.solver_options),
                 codegen=self.codegen, decoupled=self.decoupled)
        return d

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        x = (float(pose[0]), float(pose[1]), float(pose[2]))
        if not (math.isfinite(t) and math.isfinite(x[0]) and math.isfinite(x[1])
                and math.isfinite(x[2])):
            raise NonFiniteInputError(f"non-finite input at t = {t}: pose = {tuple(pose)}; "
                                      "check the state estimate")
        if self.problem is None:
            # start_run(period) builds it, so only a law never told its period gets here.
            raise OptionError("mpc: the guidance period is unknown: build it with "
                              "period=..., or call start_run(period=dt) before the first "
                              "command (qpguide.simulate does)")
        pb = self.problem
        assert pb is not None and self.backend is not None and self.period is not None
        period = self.period
        if self.accel_limit is not None or self.traction_model is not None:
            period = self.history.elapsed(t, "mpc")
        qdot_prev = self.history.qdot_prev
        preview = pb.preview(t, x, reference, getattr(self.backend, "preview_plan", None))
        u_prev = self.robot.J_pinv @ qdot_prev
        p = pb.parameters(x, preview, u_prev)
        lo, hi = pb.bounds(qdot_prev, period)
        guess = self._guess(t, preview.twist)
        t0 = time.perf_counter()
        self._backend_used = True
        plan = self.backend.solve(SolveRequest(x, p, lo, hi, guess, self.time_budget, preview))
        elapsed = time.perf_counter() - t0
        if plan.ok and self.time_budget is not None and elapsed > self.time_budget:
            plan = Plan(False, f"time budget exceeded ({elapsed * 1e3:.2f} ms > "
                        f"{self.time_budget * 1e3:.2f} ms)", plan.twists, plan.poses)
        if plan.ok:
            self.last_plan, self._t_plan = plan, t
            u0 = plan.twists[0]
            if pb.decoupled:
                u0 = self._decouple(u0, x, t, reference, preview)
            qdot = self.robot.J @ u0
        else:
            qdot = self._fallback(t, x, reference, plan.status)
        if not math.isfinite(sum(np.asarray(qdot, dtype=float).tolist())):
            raise non_finite_command(t, x, reference(t))
        # Projected onto the wheel bound, the change scaled onto the rate bounds.
        qdot = limit_command(np.asarray(qdot, dtype=float), self.robot.qdot_max,
                             self.history.qdot_prev, period, self.accel_limit,
                             self.traction_model)
        self.saturated = bool((np.abs(qdot) / self.robot.qdot_max).max() >= AT_BOUND)
        self.history.remember(qdot, t)
        return qdot

    def _decouple(self, u: Array, pose: tuple[float, float, float], t: float,
                  reference: Reference, preview: Preview | None = None) -> Array:
        """``u`` with its low-priority part projected onto that task's own ask at ``pose``."""
        pb = self.problem
        assert pb is not None
        if preview is None:
            preview = pb.preview(t, pose, reference)
        own = pb.decoupled_rows(np.asarray([pose], dtype=float), preview).own[0]
        return pb.decouple(u, own)

    def _guess(self, t: float, feedforward: Array) -> Array:
        """The stored plan at the new grid times, completed by the feed-forward plan."""
        if self.last_plan is None:
            return feedforward
        if t == self._t_plan:
            return self.last_plan.twists
        assert self.problem is not None
        offsets = self.problem.offsets
        shift = getattr(self.backend, "shifted_plan", None)
        if shift is not None:  # compiled: the same indices
            out: Array = shift(offsets, t - self._t_plan, self.last_plan.twists, feedforward)
            return out
        j = np.searchsorted(offsets, t - self._t_plan + offsets[:-1] + 1e-9, side="right") - 1
        inside = j < self.horizon
        guess = feedforward.copy()
        guess[inside] = self.last_plan.twists[j[inside]]
        return guess

    def _fallback(self, t: float, pose: tuple[float, float, float], reference: Reference,
                  status: str) -> Array:
        self.fallbacks += 1
        assert self.problem is not None
        j = self.horizon  # the interval of the stored plan that contains t (H: past its end)
        if self.last_plan is not None:
            j = int(np.searchsorted(self.problem.offsets, t - self._t_plan + 1e-9,
                                    side="right")) - 1
            j = min(max(j, 0), self.horizon)
        use_plan = self.last_plan is not None and j < self.horizon
        if not self._warned:
            self._warned = True
            what = "the previous plan" if use_plan else "the 'exact' controller"
            warnings.warn(f"mpc ({self.variant}/{self.solver}): solve failed at t = {t:.3f} s "
                          f"({status}); using {what}. Fallbacks are counted in "
                          "controller.fallbacks; further ones in this run are not warned about",
                          SolverFallbackWarning, stacklevel=4)  # + the common command path
        if use_plan:
            assert self.last_plan is not None
            u = self.last_plan.twists[j]
            if self.problem.decoupled:
                u = self._decouple(u, pose, t, reference)
            return self.robot.J @ u
        if self._exact is None:
            self._exact = ExactGuidance(self.robot, priority=self.priority,
                                        kr=self.position_task.matrix,
                                        kphi=self.heading_task.kphi)
        return self._exact.command(t, pose, reference)
