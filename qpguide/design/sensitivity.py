"""The objective along each variable through the best design, the others held."""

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
    """Variable name -> the candidates of its sweep, ascending: ``points`` values evenly
    spaced in its scale over ``+-span`` of its range about the centre (clipped to the
    bounds), and the centre."""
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
    """The sweeps of a problem (:attr:`by_variable`) through :attr:`center`, after
    :attr:`rounds` rounds; :attr:`best` is the centre unless the last round found better."""

    center: Evaluation
    best: Evaluation
    rounds: int = 0
    by_variable: dict[str, list[Evaluation]] = field(default_factory=dict)


def sweep_through_best(problem: Problem, start: Evaluation, spec: SensitivitySpec,
                       batch: Callable[[list[dict[str, float]]], list[Evaluation]],
                       best: Callable[[], Evaluation | None],
                       max_rounds: int | None = None) -> Sweeps:
    """Sweep through ``start`` (the search's best), and again through every better design
    that ``best()`` (the best of everything evaluated) finds, for at most ``max_rounds``
    (default :data:`MAX_SWEEP_ROUNDS`) rounds; each round is one ``batch``."""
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
