"""Stage 2 of the lexicographic MPC (both backends): ``min J_low + J_rate`` s.t. ``J_high <=
bound = (1 + tol) J_high* + atol``, through the scalarised ``J_low + J_rate + mu J_high``
whose minimiser's ``J_high`` decreases monotonically in the multiplier ``mu`` (Lagrangian
duality; locally for the nonlinear MPC). :func:`search_multiplier` finds the smallest
``mu`` that meets the bound by a safeguarded secant search in ``(log mu, log(J_high -
J_high*))``; every solution it returns meets the bound."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

__all__ = ["search_multiplier", "MultiplierSearch", "MU_MIN", "MU_MAX", "MAX_EVALUATIONS"]

T = TypeVar("T")

MU_MIN, MU_MAX = 1e-6, 1e12
"""Range of the multiplier searched."""

MAX_EVALUATIONS = 8
"""Largest number of scalarised solves per step."""


@dataclass(frozen=True)
class MultiplierSearch(Generic[T]):
    """Outcome of :func:`search_multiplier`: the ``result`` of the smallest feasible ``mu``
    (None if none met the bound), that ``mu`` (else the last tried, times 10: the next step
    starts from it), the scalarised solves made (``evaluations``), and whether a solve
    ``failed`` (the search stopped there)."""

    result: T | None
    mu: float
    evaluations: int
    failed: bool


def search_multiplier(solve: Callable[[float], tuple[T, float] | None], j_star: float,
                      bound: float, mu0: float) -> MultiplierSearch[T]:
    """Find the smallest ``mu`` whose scalarised minimiser keeps ``J_high <= bound``.

    ``solve``: ``mu -> (solution, J_high)`` of ``min J_low + J_rate + mu
    J_high``, or ``None`` if the solver failed; ``j_star``: stage 1's
    ``J_high*``; ``bound``: ``(1 + tol) J_high* + atol``; ``mu0``: the first
    ``mu`` (the previous step's).
    """
    slack = bound - j_star
    best: tuple[float, T] | None = None  # feasible, smallest mu
    worst: float | None = None  # infeasible, largest mu
    history: list[tuple[float, float]] = []
    mu: float | None = min(max(mu0, MU_MIN), MU_MAX)
    n = 0
    failed = False
    while mu is not None and n < MAX_EVALUATIONS:
        out = solve(mu)
        n += 1
        if out is None:
            failed = True
            break
        sol, j_high = out
        excess = max(j_high - j_star, 1e-300)
        history.append((math.log(mu), math.log(excess)))
        if excess <= slack:
            if best is None or mu < best[0]:
                best = (mu, sol)
            if excess >= 0.5 * slack:
                break
        elif worst is None or mu > worst:
            worst = mu
        if best is not None and worst is not None and best[0] <= 1.05 * worst:
            break
        mu = _next_mu(history, slack, best[0] if best else None, worst)
    if best is None:
        last = math.exp(history[-1][0]) if history else mu0
        return MultiplierSearch(None, min(10.0 * last, MU_MAX), n, failed)
    return MultiplierSearch(best[1], best[0], n, failed)


def _next_mu(history: list[tuple[float, float]], slack: float, feasible: float | None,
             infeasible: float | None) -> float | None:
    """Secant step towards ``excess = 0.75 slack``, kept inside the bracket."""
    target = math.log(0.75 * slack)
    x1, y1 = history[-1]
    guess = math.nan
    if len(history) >= 2 and history[-2][0] != x1:
        x0, y0 = history[-2]
        slope = (y1 - y0) / (x1 - x0)
        if slope < 0:
            guess = x1 + (target - y1) / slope
    elif len(history) == 1:
        # Excess ~ 1/mu^2 when no limit is active (quadratic growth about the optimum).
        guess = x1 - 0.5 * (target - y1)
    if not math.isfinite(guess):
        guess = x1 + (math.log(10.0) if y1 > target else -math.log(10.0))
    lo = math.log(infeasible) if infeasible is not None else None
    hi = math.log(feasible) if feasible is not None else None
    if lo is not None and hi is not None:
        if not lo < guess < hi:
            guess = 0.5 * (lo + hi)
    elif lo is not None:
        guess = min(max(guess, lo + math.log(2.0)), lo + math.log(1e3))
    elif hi is not None:
        guess = max(min(guess, hi - math.log(2.0)), hi - math.log(1e3))
    mu = math.exp(guess)
    if not MU_MIN <= mu <= MU_MAX:
        return None
    return mu
