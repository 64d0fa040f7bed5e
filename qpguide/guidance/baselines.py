"""The baselines the paper discusses: no saturation, per-wheel clipping, uniform scaling.

None of them depends on the priority: they act on the unsaturated command of
eq. (26), which sums all four tasks.

Weights (``docs/method.md``, "Weights"): the factor the command multiplies
every task by: 1 for ``unsaturated``, the common scale ``s`` in ``(0, 1]`` for
``scale`` (idle tasks included: the factor does not depend on the task), NaN
for ``clip``, whose command is not a weighted sum of the tasks. Capacities:
NaN (no capacity bookkeeping).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.base import TaskGuidance
from qpguide.references import Reference

__all__ = ["UnsaturatedGuidance", "ClipGuidance", "ScaleGuidance"]

_ONES = (1.0, 1.0, 1.0, 1.0)
_NAN4 = (float("nan"),) * 4


class _UnsaturatedTwist(TaskGuidance):
    uses_priority = False

    def _weights(self, norms: tuple[float, float, float, float]
                 ) -> tuple[float, float, float, float]:
        return _ONES

    def _twist(self, t: float, pose: Sequence[float], reference: Reference
               ) -> tuple[float, float, float]:
        """The unsaturated body twist of eqs. (23)-(24), ``R' v_c`` and ``w``."""
        pffx, pffy, pfbx, pfby, wff, wfb, _, _ = self.task_terms(t, pose, reference)
        return pffx + pfbx, pffy + pfby, wff + wfb


class UnsaturatedGuidance(_UnsaturatedTwist):
    """``"unsaturated"``: eq. (26) as it stands; ignores the wheel limits.

    ``weights``: 1 for every task (each enters the command whole).
    """

    name = "unsaturated"

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        qdot = self._wheel_speeds(*self._twist(t, pose, reference))
        self.weights = _ONES
        self.saturated = bool(np.any(np.abs(qdot) > self.robot.qdot_max))
        return qdot


class ClipGuidance(_UnsaturatedTwist):
    """``"clip"``: each wheel clipped to its limit, as a saturating driver does.

    Breaks the translation/rotation decoupling: the realised twist is no
    longer the commanded one, in a direction that depends on which wheels
    clip. For N > 3 the clipped speeds leave ``range(J)`` (wheels fight).

    ``weights``: NaN: the clipped command is no weighted sum of the tasks.
    """

    name = "clip"

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        qdot = self._wheel_speeds(*self._twist(t, pose, reference))
        if not math.isfinite(sum(qdot.tolist())):  # np.clip would pass NaN on
            raise self._non_finite_command()
        qmax = self.robot.qdot_max
        self.saturated = bool(np.any(np.abs(qdot) > qmax))
        self.weights = _NAN4
        return np.clip(qdot, -qmax, qmax)


class ScaleGuidance(_UnsaturatedTwist):
    """``"scale"``: the whole command scaled uniformly so the fastest wheel meets its limit.

    Keeps the direction of the twist, slows every task alike, ignores priorities.

    ``weights``: the scale ``s = min(1, 1 / max_j (|qdot_j| / qdot_max_j))`` on
    every task, in ``(0, 1]``.
    """

    name = "scale"

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        vx, vy, w = self._twist(t, pose, reference)
        load = max(abs(a * vx + b * vy + c * w) / q
                   for (a, b, c), q in zip(self._J_rows, self._qmax, strict=True))
        s = 1.0 / load if load > 1.0 else 1.0
        self.saturated = load > 1.0
        self.weights = (s, s, s, s)
        return self._bounded_wheel_speeds(s * vx, s * vy, s * w)
