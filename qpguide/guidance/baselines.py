"""The baselines the paper discusses: no saturation, per-wheel clipping, uniform scaling.

None of them depends on the priority: they act on the unsaturated command of
eq. (26), which sums all four tasks.

Weights (``docs/method.md``, "Weights"): the factor the command multiplies
every task by: 1 for ``unsaturated``, the common scale ``s`` in ``(0, 1]`` for
``scale`` (idle tasks included: the factor does not depend on the task), NaN
for ``clip``, whose command is not a weighted sum of the tasks. Capacities:
NaN (no capacity bookkeeping).

Each law's arithmetic for one run is a :func:`~qpguide.util.jit.kernel`
(:func:`unsaturated_command`, :func:`clip_command`, :func:`scale_command`),
written once: the controllers run it compiled, and ``simulate_batch``
inlines it into its loop over runs (:mod:`qpguide.guidance.workspace`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.base import TaskGuidance
from qpguide.guidance.workspace import (
    ROW_CAPACITIES,
    ROW_J0,
    ROW_J1,
    ROW_J2,
    ROW_Q,
    ROW_QMAX,
    ROW_WEIGHTS,
    bounded_wheel_speeds,
    wheel_load,
)
from qpguide.references import Reference
from qpguide.util.jit import kernel

__all__ = ["UnsaturatedGuidance", "ClipGuidance", "ScaleGuidance", "unsaturated_command",
           "clip_command", "scale_command"]

_NAN = math.nan

Array = NDArray[np.float64]


@kernel
def _report(ws: Array, weight: float) -> None:
    """The same weight on every task; no capacities (NaN)."""
    for h in range(4):
        ws[ROW_WEIGHTS, h] = weight
        ws[ROW_CAPACITIES, h] = _NAN


@kernel
def _unsaturated_wheels(ws: Array, n: int, vx: float, vy: float, w: float,
                        clip: bool) -> tuple[bool, bool]:
    """``qdot = J [vx, vy, w]`` into the command row, clipped to the bound with ``clip``;
    returns ``(a wheel beyond its limit, finite)`` (finite: its sum in wheel order)."""
    total = 0.0
    beyond = False
    for j in range(n):
        v = ws[ROW_J0, j] * vx + ws[ROW_J1, j] * vy + ws[ROW_J2, j] * w
        total += v
        m = ws[ROW_QMAX, j]
        if math.fabs(v) > m:
            beyond = True
        if clip:
            v = m if v > m else -m if v < -m else v
        ws[ROW_Q, j] = v
    return beyond, math.isfinite(total)


@kernel
def unsaturated_command(ws: Array, n: int, ja_inf: float, position_first: bool, c1: float,
                        pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                        wfb: float) -> tuple[bool, bool]:
    """eq. (26) as it stands: the unsaturated twist of eqs. (23)-(24) as wheel speeds.
    Returns ``(a wheel beyond its limit, finite)``."""
    _report(ws, 1.0)
    return _unsaturated_wheels(ws, n, pffx + pfbx, pffy + pfby, wff + wfb, False)


@kernel
def clip_command(ws: Array, n: int, ja_inf: float, position_first: bool, c1: float,
                 pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                 wfb: float) -> tuple[bool, bool]:
    """Each wheel of eq. (26) clipped to its limit. Returns ``(clipped, finite)``."""
    _report(ws, _NAN)
    return _unsaturated_wheels(ws, n, pffx + pfbx, pffy + pfby, wff + wfb, True)


@kernel
def scale_command(ws: Array, n: int, ja_inf: float, position_first: bool, c1: float,
                  pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                  wfb: float) -> tuple[bool, bool]:
    """eq. (26) scaled uniformly by ``s = min(1, 1 / max_j |qdot_j| / qdot_max_j)``.
    Returns ``(scaled, finite)``."""
    vx, vy, w = pffx + pfbx, pffy + pfby, wff + wfb
    load = wheel_load(ws, n, vx, vy, w)
    scaled = load > 1.0
    s = 1.0 / load if scaled else 1.0
    _report(ws, s)
    return scaled, bounded_wheel_speeds(ws, n, s * vx, s * vy, s * w)


class _UnsaturatedTwist(TaskGuidance):
    uses_priority = False


class UnsaturatedGuidance(_UnsaturatedTwist):
    """``"unsaturated"``: eq. (26) as it stands; ignores the wheel limits.

    ``weights``: 1 for every task (each enters the command whole).
    """

    name = "unsaturated"
    kernel = staticmethod(unsaturated_command)

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        # An overflowing command is returned as it is, for the common command path to
        # refuse (NonFiniteCommandError): this law has no bound to hold it within.
        return self._law_command(self.task_terms(t, pose, reference), refuse_overflow=False)


class ClipGuidance(_UnsaturatedTwist):
    """``"clip"``: each wheel clipped to its limit, as a saturating driver does.

    Breaks the translation/rotation decoupling: the realised twist is no
    longer the commanded one, in a direction that depends on which wheels
    clip. For N > 3 the clipped speeds leave ``range(J)`` (wheels fight).

    ``weights``: NaN: the clipped command is no weighted sum of the tasks.
    """

    name = "clip"
    kernel = staticmethod(clip_command)


class ScaleGuidance(_UnsaturatedTwist):
    """``"scale"``: the whole command scaled uniformly so the fastest wheel meets its limit.

    Keeps the direction of the twist, slows every task alike, ignores priorities.

    ``weights``: the scale ``s = min(1, 1 / max_j (|qdot_j| / qdot_max_j))`` on
    every task, in ``(0, 1]``.
    """

    name = "scale"
    kernel = staticmethod(scale_command)
