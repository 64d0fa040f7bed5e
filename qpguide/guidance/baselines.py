"""The baselines the paper discusses: no saturation, per-wheel clipping, uniform scaling.

They act on the unsaturated command of eq. (26), whatever the priority; each law's
per-run arithmetic is a kernel (:mod:`qpguide.guidance.workspace`). Weights:
``docs/method.md``, "Weights".
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.base import TaskGuidance
from qpguide.guidance.workspace import ROW_CAPACITIES, ROW_WEIGHTS, wheel_load, wheel_speeds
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
def unsaturated_command(ws: Array, n: int, ja_inf: float, position_first: bool, c1: float,
                        pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                        wfb: float) -> tuple[bool, bool]:
    """eq. (26) as it stands: the unsaturated twist of eqs. (23)-(24) as wheel speeds.
    Returns ``(a wheel beyond its limit, finite)``."""
    _report(ws, 1.0)
    return wheel_speeds(ws, n, pffx + pfbx, pffy + pfby, wff + wfb, False)


@kernel
def clip_command(ws: Array, n: int, ja_inf: float, position_first: bool, c1: float,
                 pffx: float, pffy: float, pfbx: float, pfby: float, wff: float,
                 wfb: float) -> tuple[bool, bool]:
    """Each wheel of eq. (26) clipped to its limit. Returns ``(clipped, finite)``."""
    _report(ws, _NAN)
    return wheel_speeds(ws, n, pffx + pfbx, pffy + pfby, wff + wfb, True)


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
    return scaled, wheel_speeds(ws, n, s * vx, s * vy, s * w, True)[1]


class _UnsaturatedTwist(TaskGuidance):
    uses_priority = False


class UnsaturatedGuidance(_UnsaturatedTwist):
    """``"unsaturated"``: eq. (26) as it stands; ignores the wheel limits."""

    name = "unsaturated"
    kernel = staticmethod(unsaturated_command)

    def command(self, t: float, pose: Sequence[float], reference: Reference) -> NDArray[np.float64]:
        # An overflowing command is returned as it is, for the common command path to
        # refuse (NonFiniteCommandError): this law has no bound to hold it within.
        return self._law_command(self.task_terms(t, pose, reference), refuse_overflow=False)


class ClipGuidance(_UnsaturatedTwist):
    """``"clip"``: each wheel clipped to its limit, as a saturating driver does.

    Breaks the translation/rotation decoupling (the realised twist turns with the
    wheels that clip); for N > 3 the clipped speeds leave ``range(J)``.
    """

    name = "clip"
    kernel = staticmethod(clip_command)


class ScaleGuidance(_UnsaturatedTwist):
    """``"scale"``: the whole command scaled uniformly so the fastest wheel meets its limit
    (the twist's direction kept, every task slowed alike)."""

    name = "scale"
    kernel = staticmethod(scale_command)
