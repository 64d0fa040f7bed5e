"""The searches: scipy's differential evolution (vectorised), and a grid.

Both hand whole batches of candidates to a ``batch`` function (one call of
the study runner per batch: :class:`~qpguide.design.evaluate.Evaluator`).

Differential evolution runs ``vectorized=True`` (the whole population at once),
seeded with ``rng=seed``, without polishing (it would evaluate one candidate at a
time, and settling times are step functions of the gains). Constraints go to scipy
as one :class:`~scipy.optimize.NonlinearConstraint` of the summed violations
(Lampinen's rule); the constraint and the objective read the same cached
evaluations, so a population costs one batch.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from qpguide.design.evaluate import Evaluation
from qpguide.design.schema import OptimizerSpec, Problem, Variable, grid_points

__all__ = ["differential_evolution_search", "grid_search", "values_of", "Batch",
           "de_population", "de_candidates"]

Batch = Callable[[list[dict[str, float]]], list[Evaluation]]
"""Evaluates the candidates (variable name -> value) as one batch."""

Extra = Callable[[Evaluation], float]


def values_of(variables: Sequence[Variable], u: NDArray[np.float64]) -> dict[str, float]:
    """Variable values (rounded) of the optimiser coordinates ``u``."""
    return {v.name: v.from_unit(float(x)) for v, x in zip(variables, u, strict=True)}


def de_population(n_variables: int, popsize: int) -> int:
    """Members of scipy's population: ``popsize`` per variable, at least 5."""
    return max(5, popsize * n_variables)


def de_candidates(n_variables: int, popsize: int, maxiter: int) -> int:
    """Most candidates one search of :func:`differential_evolution_search` evaluates: the
    initial population and one population per generation (``maxiter``)."""
    return de_population(n_variables, popsize) * (maxiter + 1)


def differential_evolution_search(problem: Problem, batch: Batch, opt: OptimizerSpec,
                                  n_constraints: int, *, maxiter: int | None = None,
                                  extra: Extra | None = None) -> None:
    """Minimise the objective of ``problem`` by scipy's differential evolution.

    Parameters
    ----------
    problem : Problem
    batch : callable
        Evaluates a list of candidates (:data:`Batch`).
    opt : OptimizerSpec
        ``seed``, ``maxiter``, ``popsize``, ``tol``, ``init``.
    n_constraints : int
        Number of constraints of the design (0: none passed to scipy).
    maxiter : int, optional
        Overrides ``opt.maxiter`` (the epsilon-constraint levels).
    extra : callable, optional
        A further constraint violation of an evaluation (``> 0``: violated),
        e.g. an epsilon level of the second objective.
    """
    from scipy.optimize import NonlinearConstraint, differential_evolution

    variables = problem.variables
    bounds = [v.unit_bounds for v in variables]
    integrality = [v.integer and v.scale == "linear" for v in variables]
    m = n_constraints + (1 if extra is not None else 0)

    def population(U: NDArray[np.float64]) -> list[Evaluation]:
        return batch([values_of(variables, U[:, j]) for j in range(U.shape[1])])

    def objective(U: NDArray[np.float64]) -> NDArray[np.float64]:
        U = U.reshape(len(variables), -1)
        if U.shape[1] == 0:
            return np.zeros(0)
        return np.array([ev.objective for ev in population(U)], dtype=float)

    def violations(U: NDArray[np.float64]) -> NDArray[np.float64]:
        if U.ndim == 1:  # scipy's probe for the number of components: nothing to evaluate
            return np.zeros(m)
        out = np.zeros((m, U.shape[1]))
        for j, ev in enumerate(population(U)):
            vals = list(ev.score.violations.values())
            if extra is not None:
                vals.append(extra(ev))
            out[:, j] = vals
        return out

    constraints = (NonlinearConstraint(violations, -np.inf, 0.0),) if m else ()
    differential_evolution(
        objective, bounds, maxiter=opt.maxiter if maxiter is None else maxiter,
        popsize=opt.popsize, tol=opt.tol, init=opt.init, rng=opt.seed, polish=False,
        updating="deferred", vectorized=True, constraints=constraints,
        integrality=integrality if any(integrality) else None)


def grid_search(problem: Problem, batch: Batch, opt: OptimizerSpec) -> None:
    """Evaluate the full grid of ``problem`` (``opt.points`` per variable) as one batch.

    Points are evenly spaced in each variable's scale (log-spaced with
    ``scale = "log"``), ends included; an integer variable takes whole values.
    """
    axes = []
    for v in problem.variables:
        n = grid_points(v, opt.points)
        lo, hi = v.unit_bounds
        axes.append(sorted({v.from_unit(float(u)) for u in np.linspace(lo, hi, n)}))
    names = [v.name for v in problem.variables]
    batch([dict(zip(names, p, strict=True)) for p in itertools.product(*axes)])
