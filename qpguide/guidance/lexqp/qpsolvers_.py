"""Any solver of ``qpsolvers``: level 1 built and solved from scratch every step."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import OptionError, SolverError, SolverNotFoundError
from qpguide.guidance.lexqp.backend import EPS, SequentialBackend

__all__ = ["QpsolversBackend", "QPSOLVERS_SETTINGS", "ITERATION_LIMIT_KEY"]

Array = NDArray[np.float64]


QPSOLVERS_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": EPS, "eps_rel": EPS, "polishing": False, "check_dualgap": False,
             "scaling": 0},
    # Without its duality-gap test ProxQP stops up to 1e-4 short of the optimum on
    # level 1 (its Hessian is singular: the free components have no cost).
    "proxqp": {"eps_abs": EPS, "eps_rel": 0.0, "check_duality_gap": True,
               "eps_duality_gap_abs": 1e-9, "eps_duality_gap_rel": 0.0},
    "clarabel": {"tol_feas": 1e-9, "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9},
    "daqp": {"primal_tol": 1e-9},
}
"""Tight tolerances for the ``qpsolvers`` backends whose setting names are known."""

ITERATION_LIMIT_KEY = {"osqp": "max_iter", "proxqp": "max_iter", "clarabel": "max_iter",
                        "daqp": "iter_limit", "piqp": "max_iter", "scs": "max_iters",
                        "ecos": "max_iters", "cvxopt": "maxiters", "qpalm": "maxiter"}
"""Name of the iteration-limit setting of the ``qpsolvers`` backends that have one."""


class QpsolversBackend(SequentialBackend):
    """Any ``qpsolvers`` backend: level 1 as ``G xi <= h`` (``G = [Jn; -Jn]``,
    ``h = [hi; -lo]``), built and solved from scratch every step, with the tolerances
    of :data:`QPSOLVERS_SETTINGS`; the reference for :class:`~.osqp_.OsqpBackend`.

    Parameters
    ----------
    solver : str
        A name from ``qpsolvers.available_solvers``.
    """

    name = "qpsolvers"

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None, solver: str = "osqp") -> None:
        super().__init__(Jn, first, max_iter, solver_options)
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise SolverNotFoundError(
                f"solver: qpsolvers backend {solver!r} is not installed; installed: "
                f"{', '.join(qpsolvers.available_solvers)} (install more with "
                f"`pip install qpsolvers[{solver}]`)"
            )
        self.solver = solver
        self._kwargs = dict(QPSOLVERS_SETTINGS.get(solver, {}))
        if max_iter is not None:
            key = ITERATION_LIMIT_KEY.get(solver)
            if key is None:
                raise OptionError(f"max_iter: not supported for qpsolvers backend {solver!r}; "
                                 f"supported for {', '.join(sorted(ITERATION_LIMIT_KEY))}")
            self._kwargs[key] = max_iter
        self._kwargs.update(self.solver_options)
        self._P1 = np.diag(self._mask1)
        self._G1 = np.vstack([self.Jn, -self.Jn])
        self._solve_problem = qpsolvers.solve_problem
        self._problem = qpsolvers.Problem

    def level1(self, d: Array, lo: Array, hi: Array) -> Array:
        h = np.concatenate([hi, -lo])
        keep = np.isfinite(h)  # an unbounded side is no constraint
        problem = self._problem(self._P1, -self._mask1 * d, self._G1[keep], h[keep])
        with warnings.catch_warnings():
            # qpsolvers warns on failure itself; lexqp issues one warning per run instead.
            warnings.simplefilter("ignore")
            try:
                sol = self._solve_problem(problem, solver=self.solver, **self._kwargs)
            except Exception as exc:  # a backend may raise instead of reporting failure
                raise SolverError(f"qpsolvers/{self.solver} level 1: {exc}", status=repr(exc),
                                  problem=problem) from exc
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            raise SolverError(f"qpsolvers/{self.solver} level 1: no solution found",
                              status="not found", problem=problem)
        return np.asarray(sol.x, dtype=float)
