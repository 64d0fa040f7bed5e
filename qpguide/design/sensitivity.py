"""The objective along each variable through the optimum, the others held.

For each variable, ``points`` values evenly spaced (in its scale) over
``+-span`` of its range about the optimum, clipped to the bounds; the
optimum itself is one of them. All sweeps of a problem are one batch.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from qpguide.design.schema import Problem, SensitivitySpec

__all__ = ["sweep_points"]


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
