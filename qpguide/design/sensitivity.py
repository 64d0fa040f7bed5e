"""The objective along each variable through the best design, the others held.

For each variable, ``points`` values evenly spaced (in its scale) over
``+-span`` of its range about the centre, clipped to the bounds; the centre
itself is one of them. All sweeps of a problem are one batch.

The sweeps are centred on the best design found (:func:`sweep_through_best`):
the first round goes through the search's best; when a sweep point beats it,
the sweeps are made again through that point, for at most
:data:`MAX_SWEEP_ROUNDS` rounds. The design reported as best is then the
centre of the sweeps shown, unless the last round allowed still found a
better point (the report says so).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from qpguide.design.evaluate import Evaluation
from qpguide.design.schema import Problem, SensitivitySpec

__all__ = ["sweep_points", "sweep_through_best", "Sweeps", "MAX_SWEEP_ROUNDS"]

MAX_SWEEP_ROUNDS = 4
"""Most rounds of sensitivity sweeps of one problem: the first through the search's best,
each further one through the better design the round before found."""


def sweep_points(problem: Problem, center: Mapping[str, float], spec: SensitivitySpec
                 ) -> dict[str, list[dict[str, float]]]:
    """Variable name -> the candidates of its sweep (ascending in the variable)."""
    out: dict[str, list[dict[str, float]]] = {}
    if spec.points == 0:
        return out
    for v in problem.variables:
        lo, hi = v.unit_bounds
        c = v.to_unit(center[v.name])
        half = spec.span * (hi - lo)
        a, b = max(lo, c - half), min(hi, c + half)
        values = {v.from_unit(float(u)) for u in np.linspace(a, b, spec.points)}
        values.add(float(center[v.name]))
        out[v.name] = [{**center, v.name: x} for x in sorted(values)]
    return out


@dataclass
class Sweeps:
    """The sensitivity sweeps of a problem and where they are centred.

    Attributes
    ----------
    center : Evaluation
        The design the sweeps (:attr:`by_variable`) go through.
    best : Evaluation
        The best design after the last round: :attr:`center`, unless the
        last round allowed (:data:`MAX_SWEEP_ROUNDS`) found a better one.
    rounds : int
        Rounds of sweeps evaluated (1: the search's best was not beaten).
    by_variable : dict
        Variable name -> the evaluations of its sweep through :attr:`center`.
    """

    center: Evaluation
    best: Evaluation
    rounds: int = 0
    by_variable: dict[str, list[Evaluation]] = field(default_factory=dict)


def sweep_through_best(problem: Problem, start: Evaluation, spec: SensitivitySpec,
                       batch: Callable[[list[dict[str, float]]], list[Evaluation]],
                       best: Callable[[], Evaluation | None],
                       max_rounds: int | None = None) -> Sweeps:
    """Sweep through ``start``, and again through every better design a sweep finds.

    Parameters
    ----------
    problem : Problem
    start : Evaluation
        The search's best design.
    spec : SensitivitySpec
        ``points`` and ``span`` (:func:`sweep_points`).
    batch : callable
        Evaluates a list of candidates as one batch (points evaluated before
        come back from the evaluator's cache, not simulated again).
    best : callable
        The best design of everything evaluated so far
        (:func:`~qpguide.design.pareto.best_of` over the search space).
    max_rounds : int, optional
        Cap on the rounds (default :data:`MAX_SWEEP_ROUNDS`).

    Returns
    -------
    Sweeps
    """
    cap = MAX_SWEEP_ROUNDS if max_rounds is None else max_rounds
    out = Sweeps(center=start, best=start)
    center = start
    while out.rounds < cap:
        plan = sweep_points(problem, center.values, spec)
        flat = [c for cands in plan.values() for c in cands]
        if not flat:
            break
        done = batch(flat)
        out.rounds += 1
        out.center = center
        out.by_variable = {}
        i = 0
        for name, cands in plan.items():
            out.by_variable[name] = done[i:i + len(cands)]
            i += len(cands)
        found = best()
        out.best = found if found is not None else center
        if out.best.candidate == center.candidate:
            break
        center = out.best
    return out
