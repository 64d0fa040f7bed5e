"""The Pareto front of a design's two objectives, and the pick of its best design.

The front is the non-dominated set of every feasible candidate evaluated; with ``method =
"epsilon"`` differential evolution first minimises the objective under each of ``points``
levels of the second (:func:`epsilon_levels`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from qpguide.design.evaluate import Evaluation

__all__ = ["nondominated", "best_of", "epsilon_levels"]


def nondominated(evaluations: Sequence[Evaluation]) -> list[Evaluation]:
    """Feasible evaluations that no other feasible one dominates in (objective, second),
    sorted by the objective (duplicates of a point keep the first evaluated)."""
    pts = [e for e in evaluations if e.feasible and e.score.second is not None
           and math.isfinite(e.objective) and math.isfinite(float(e.score.second))]
    pts.sort(key=lambda e: (e.objective, float(e.score.second or 0.0), e.index))
    front: list[Evaluation] = []
    best_second = math.inf
    for e in pts:
        s = float(e.score.second or 0.0)
        if s < best_second:
            front.append(e)
            best_second = s
    return front


def best_of(evaluations: Sequence[Evaluation]) -> Evaluation | None:
    """The feasible evaluation of least objective; ties go to the smaller second
    objective, then to the earlier evaluation. ``None`` if none is feasible."""
    ok = [e for e in evaluations if e.feasible and math.isfinite(e.objective)]
    if not ok:
        return None
    return min(ok, key=lambda e: (e.objective,
                                  float(e.score.second) if e.score.second is not None else 0.0,
                                  e.index))


def epsilon_levels(front: Sequence[Evaluation], points: int) -> list[float]:
    """``points`` levels of the second objective spanning the ``front`` (ends included);
    fewer when the front has a single value."""
    seconds = sorted({float(e.score.second) for e in front if e.score.second is not None})
    if len(seconds) < 2:
        return seconds
    return [float(v) for v in np.linspace(seconds[0], seconds[-1], points)]
