"""The searches: scipy's differential evolution (vectorised), and a grid; both hand whole
batches of candidates to a ``batch`` function (one study-runner call each)."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from qpguide.design.evaluate import Evaluation
from qpguide.design.schema import OptimizerSpec, Problem, Variable, grid_points

__all__ = ["differential_evolution_search", "grid_search", "values_of", "Batch",
           "de_candidates"]

Batch = Callable[[list[dict[str, float]]], list[Evaluation]]
"""Evaluates the candidates (variable name -> value) as one batch."""

Extra = Callable[[Evaluation], float]


def values_of(variables: Sequence[Variable], u: NDArray[np.float64]) -> dict[str, float]:
    """Variable values (rounded) of the optimiser coordinates ``u``."""
    return {v.name: v.from_unit(float(x)) for v, x in zip(variables, u, strict=True)}


def de_candidates(n_variables: int, popsize: int, maxiter: int) -> int:
    """Most candidates one search of :func:`differential_evolution_search` evaluates: the
    initial population (``popsize`` per variable, at least 5) and one per generation."""
    return max(5, popsize * n_variables) * (maxiter + 1)


def differential_evolution_search(problem: Problem, batch: Batch, opt: OptimizerSpec,
                                  n_constraints: int, *, maxiter: int | None = None,
                                  extra: Extra | None = None) -> None:
    """Minimise the objective of ``problem`` by scipy's differential evolution.

    The whole population is one batch, without polishing (it would evaluate one
    candidate at a time, and settling times are step functions of the gains); the
    ``n_constraints`` violations, and ``extra`` (a further one, e.g. an epsilon level),
    go to scipy as one :class:`~scipy.optimize.NonlinearConstraint` (Lampinen's rule).
    ``maxiter`` overrides ``opt.maxiter``.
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
    """Evaluate the full grid of ``problem`` as one batch: ``opt.points`` per variable,
    evenly spaced in its scale, ends included (an integer variable: whole values)."""
    axes = []
    for v in problem.variables:
        n = grid_points(v, opt.points)
        lo, hi = v.unit_bounds
        axes.append(sorted({v.from_unit(float(u)) for u in np.linspace(lo, hi, n)}))
    names = [v.name for v in problem.variables]
    batch([dict(zip(names, p, strict=True)) for p in itertools.product(*axes)])
