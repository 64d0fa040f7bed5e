"""``"mpc"``: priority-aware model predictive guidance.

Every guidance step samples the reference over the horizon, solves the MPC
of :mod:`.problem` (LTV/OSQP or nonlinear CasADi backend), applies the first
twist as wheel speeds and keeps the plan. A step whose solve fails or
exceeds the time budget falls back to the previous plan at the current time
(the plan shifted by the elapsed steps), or, when no plan is left, to the
``"exact"`` controller; each fallback is counted in ``fallbacks`` and the
first of a run is warned about. The command is always projected onto the
wheel bound (:func:`qpguide.limits.project_to_bound`) and, with ``a_max``,
its change is scaled onto the acceleration bound.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.errors import NonFiniteInputError
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.mpc.plan import Plan, PlanSolver, SolveRequest
from qpguide.guidance.mpc.problem import MPCProblem
from qpguide.guidance.qp_backends import SolverFallbackWarning
from qpguide.limits import project_to_bound
from qpguide.references import Reference
from qpguide.robot.model import Robot

__all__ = ["MPCGuidance", "VARIANTS", "PRIORITY_MODES", "SOLVERS", "AT_BOUND"]

Array = NDArray[np.float64]

VARIANTS = ("ltv", "nonlinear")
PRIORITY_MODES = ("weighted", "lexicographic")
SOLVERS: dict[str, tuple[str, ...]] = {"ltv": ("osqp",), "nonlinear": ("sqpmethod", "ipopt")}
"""Solvers of each variant; the first is the default."""

AT_BOUND = 1.0 - 1e-4
"""A command using this fraction of a wheel's limit counts as saturated (solver tolerance)."""


def _positive(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be finite and > 0 [{unit}], got {value!r}")
    return v


class MPCGuidance(GuidanceLaw):
    """Model predictive guidance with strict or weighted task priorities.

    Parameters
    ----------
    robot, priority, kr, kphi
        As for every controller (:class:`~qpguide.guidance.base.GuidanceLaw`);
        ``kr``, ``kphi`` set the task costs (see :mod:`.problem`).
    horizon : int
        ``H``, prediction steps (>= 1).
    step : float
        ``h``, prediction step [s] of the intervals after the first; may
        exceed the guidance period (the default looks about 2 s ahead and
        is re-solved at every guidance step).
    variant : {"ltv", "nonlinear"}
        Linear time-varying MPC on OSQP (fast), or the nonlinear
        multiple-shooting MPC in CasADi.
    priority_mode : {"weighted", "lexicographic"}
        Weighted costs (``priority_weight : 1``), or high-priority cost first
        and the low-priority one subject to it (``lexicographic_tol``).
    solver : str, optional
        ``"osqp"`` for ``"ltv"``; ``"sqpmethod"`` (SQP with OSQP as QP
        solver, default) or ``"ipopt"`` for ``"nonlinear"``.
    a_max : float or (N,) array_like, optional
        Wheel acceleration limits [rad/s^2]; ``None`` for none.
    time_budget : float, optional
        Wall time allowed per solve [s]; a slower solve is discarded and
        counted as a fallback. ``None``: no budget.
    priority_weight : float
        Weighted mode: weight of the high-priority cost.
    rate_weight : float
        Weight of the input-rate regularisation (>= 0).
    lexicographic_tol : float
        Lexicographic mode: the high-priority cost may exceed its optimum by
        this fraction (plus ``1e-9``).
    period : float
        Guidance period [s]: the length of the first prediction interval
        (the command is held that long; :mod:`.problem`), and the time
        assumed since the previous command at the first call (the
        acceleration limit of later calls uses the measured time).
    solver_options : dict, optional
        Options passed to the backend (OSQP settings for ``"ltv"``, CasADi
        ``nlpsol`` options for ``"nonlinear"``).
    codegen : bool
        Nonlinear MPC only: generate C code of the NLP functions, compile it
        with the system C compiler at first use and load it; cached in the
        user cache directory (:mod:`.codegen`).
    """

    name = "mpc"

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, horizon: int = 20, step: float = 0.1, variant: str = "ltv",
                 priority_mode: str = "weighted", solver: str | None = None,
                 a_max: float | ArrayLike | None = None, time_budget: float | None = None,
                 priority_weight: float = 1000.0, rate_weight: float = 1e-3,
                 lexicographic_tol: float = 1e-3, period: float = 0.01,
                 solver_options: dict[str, Any] | None = None, codegen: bool = False) -> None:
        super().__init__(robot, priority, kr, kphi)
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise ValueError(f"horizon: must be an integer >= 1 (steps), got {horizon!r}")
        step = _positive("step", step, "s")
        if variant not in VARIANTS:
            raise ValueError(f"variant: unknown value {variant!r}; use 'ltv' or 'nonlinear'")
        if priority_mode not in PRIORITY_MODES:
            raise ValueError(f"priority_mode: unknown value {priority_mode!r}; "
                             "use 'weighted' or 'lexicographic'")
        solver = SOLVERS[variant][0] if solver is None else solver
        if solver not in SOLVERS[variant]:
            raise ValueError(f"solver: {solver!r} is not a solver of variant {variant!r}; "
                             f"use one of {', '.join(SOLVERS[variant])}")
        amax: Array | None = None
        if a_max is not None:
            amax = np.asarray(a_max, dtype=float)
            if amax.ndim == 0:
                amax = np.full(robot.n_wheels, float(amax))
            if amax.shape != (robot.n_wheels,):
                raise ValueError(f"a_max: give one value or one per wheel ({robot.n_wheels}) "
                                 f"[rad/s^2], got {a_max!r}")
            if not (np.all(np.isfinite(amax)) and np.all(amax > 0)):
                raise ValueError(f"a_max: must be finite and > 0 [rad/s^2] for every wheel, "
                                 f"got {a_max!r}")
        if time_budget is not None:
            time_budget = _positive("time_budget", time_budget, "s")
        priority_weight = _positive("priority_weight", priority_weight, "1")
        if not (math.isfinite(rate_weight) and rate_weight >= 0):
            raise ValueError(f"rate_weight: must be finite and >= 0, got {rate_weight!r}")
        lexicographic_tol = _positive("lexicographic_tol", lexicographic_tol, "1")
        self.period = _positive("period", period, "s")
        if codegen and variant != "nonlinear":
            raise ValueError("codegen: only the 'nonlinear' variant generates code; "
                             "drop codegen=True or set variant='nonlinear'")
        self.codegen = bool(codegen)
        self.horizon = int(horizon)
        self.step = step
        self.variant = variant
        self.priority_mode = priority_mode
        self.solver = solver
        self.a_max = amax
        self.time_budget = time_budget
        self.problem = MPCProblem(robot, self.horizon, step, self.period, self.position_task,
                                  self.heading_task, priority, priority_weight,
                                  float(rate_weight), amax)
        self.lexicographic_tol = lexicographic_tol
        self.backend: PlanSolver = self._backend(solver_options or {})
        self._exact: GuidanceLaw | None = None
        self.last_plan: Plan | None = None
        """The plan of the last successful solve."""
        self.last_status = ""
        self._reset_run()

    def _backend(self, options: dict[str, Any]) -> PlanSolver:
        if self.variant == "ltv":
            from qpguide.guidance.mpc.ltv import LTVSolver

            return LTVSolver(self.problem, self.priority_mode, self.lexicographic_tol, options)
        from qpguide.guidance.mpc.nonlinear import NonlinearSolver

        return NonlinearSolver(self.problem, self.priority_mode, self.lexicographic_tol,
                               self.solver, options, codegen=self.codegen)

    def _reset_run(self) -> None:
        self._plan: Plan | None = None
        self._t_plan = 0.0
        self._t_last: float | None = None
        self._qdot_prev = np.zeros(self.robot.n_wheels)
        self._warned = False
        self.last_plan = None

    def reset(self) -> None:
        super().reset()
        self.backend.reset()
        if self._exact is not None:
            self._exact.reset()
        self._reset_run()

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        pb = self.problem
        d.update(horizon=self.horizon, step=self.step, variant=self.variant,
                 priority_mode=self.priority_mode, solver=self.solver,
                 a_max=None if self.a_max is None else tuple(self.a_max.tolist()),
                 time_budget=self.time_budget, priority_weight=pb.priority_weight,
                 rate_weight=pb.rate_weight, lexicographic_tol=self.lexicographic_tol,
                 period=self.period, codegen=self.codegen)
        return d

    # ---------------------------------------------------------------- command
    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        x = (float(pose[0]), float(pose[1]), float(pose[2]))
        if not (math.isfinite(t) and all(math.isfinite(v) for v in x)):
            raise NonFiniteInputError(f"non-finite input at t = {t}: pose = {tuple(pose)}; "
                                      "check the state estimate")
        pb = self.problem
        period = self.period
        if self._t_last is not None and t > self._t_last:
            period = t - self._t_last
        preview = pb.preview(t, x, reference)
        u_prev = self.robot.J_pinv @ self._qdot_prev
        p = pb.parameters(x, preview, u_prev)
        lo, hi = pb.bounds(self._qdot_prev, period)
        guess = self._guess(t, preview.twist)
        t0 = time.perf_counter()
        plan = self.backend.solve(SolveRequest(x, p, lo, hi, guess, self.time_budget))
        elapsed = time.perf_counter() - t0
        self.last_status = plan.status
        if plan.ok and self.time_budget is not None and elapsed > self.time_budget:
            plan = Plan(False, f"time budget exceeded ({elapsed * 1e3:.2f} ms > "
                        f"{self.time_budget * 1e3:.2f} ms)", plan.twists, plan.poses)
            self.last_status = plan.status
        if plan.ok:
            self._plan, self._t_plan = plan, t
            self.last_plan = plan
            qdot = self.robot.J @ plan.twists[0]
        else:
            qdot = self._fallback(t, x, reference, plan.status)
        qdot = self._limit(qdot, period)
        self.saturated = bool(np.max(np.abs(qdot) / self.robot.qdot_max) >= AT_BOUND)
        self._qdot_prev = qdot
        self._t_last = t
        return qdot

    def _plan_index(self, t: float) -> int:
        """Index of the interval of the stored plan that contains ``t`` (``H`` if past its end)."""
        j = int(np.searchsorted(self.problem.offsets, t - self._t_plan + 1e-9, side="right")) - 1
        return min(max(j, 0), self.horizon)

    def _guess(self, t: float, feedforward: Array) -> Array:
        """The stored plan at the new grid times, completed by the feed-forward plan."""
        if self._plan is None:
            return feedforward
        if t == self._t_plan:
            return self._plan.twists
        offsets = self.problem.offsets
        j = np.searchsorted(offsets, t - self._t_plan + offsets[:-1] + 1e-9, side="right") - 1
        inside = j < self.horizon
        guess = feedforward.copy()
        guess[inside] = self._plan.twists[j[inside]]
        return guess

    def _fallback(self, t: float, pose: tuple[float, float, float], reference: Reference,
                  status: str) -> Array:
        self.fallbacks += 1
        j = self._plan_index(t) if self._plan is not None else self.horizon
        use_plan = self._plan is not None and j < self.horizon
        if not self._warned:
            self._warned = True
            what = "the previous plan" if use_plan else "the 'exact' controller"
            warnings.warn(f"mpc ({self.variant}/{self.solver}): solve failed at t = {t:.3f} s "
                          f"({status}); using {what}. Fallbacks are counted in "
                          "controller.fallbacks; further ones in this run are not warned about",
                          SolverFallbackWarning, stacklevel=3)
        if use_plan:
            assert self._plan is not None
            return self.robot.J @ self._plan.twists[j]
        return self._exact_controller().command(t, pose, reference)

    def _exact_controller(self) -> GuidanceLaw:
        if self._exact is None:
            from qpguide.guidance.registry import make_controller

            pt = self.position_task.kr
            kr = np.array([[pt[0], pt[1]], [pt[1], pt[2]]])
            self._exact = make_controller("exact", self.robot, priority=self.priority, kr=kr,
                                          kphi=self.heading_task.kphi)
        return self._exact

    def _limit(self, qdot: Array, period: float) -> Array:
        """Scale the change onto the acceleration bound, then project onto the wheel bound."""
        qmax = self.robot.qdot_max
        qdot = project_to_bound(np.asarray(qdot, dtype=float), qmax)
        if self.a_max is not None:
            dq = qdot - self._qdot_prev
            room = self.a_max * period
            load = float(np.max(np.abs(dq) / room))
            if load > 1.0:
                qdot = self._qdot_prev + dq / load
            qdot = project_to_bound(qdot, qmax)
        return qdot
