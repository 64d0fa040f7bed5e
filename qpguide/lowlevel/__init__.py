"""Low-level wheel-speed loops of the dynamic plant: ``"pid"`` and ``"computed_torque"``.

:func:`make_lowlevel` builds one by name; options are the keyword arguments
of the class after ``model`` and ``period``, and an unknown option is refused
(an ignored, misspelt option would silently change results).
"""

from __future__ import annotations

import inspect
from typing import Any

from qpguide.errors import OptionError, UnknownOptionError
from qpguide.lowlevel.base import LowLevelController
from qpguide.lowlevel.computed_torque import ComputedTorque
from qpguide.lowlevel.pid import PIDServo
from qpguide.lowlevel.pid_design import PIDGains
from qpguide.robot.dynamics import DynamicModel

__all__ = ["LowLevelController", "PIDServo", "PIDGains", "ComputedTorque", "LOWLEVELS",
           "make_lowlevel"]

LOWLEVELS: dict[str, type[LowLevelController]] = {
    "pid": PIDServo,
    "computed_torque": ComputedTorque,
}
"""Low-level loops by name."""


def make_lowlevel(name: str, model: DynamicModel, period: float,
                  **options: Any) -> LowLevelController:
    """Build the low-level loop ``name`` for ``model`` at sample period ``period`` [s].

    Raises
    ------
    OptionError
        Unknown name or bad option value.
    UnknownOptionError
        Unknown option (also a ``TypeError``).
    """
    try:
        cls = LOWLEVELS[name]
    except (KeyError, TypeError):
        raise OptionError(f"lowlevel: unknown value {name!r}; use one of "
                          f"{', '.join(LOWLEVELS)}") from None
    params = inspect.signature(cls.__init__).parameters
    known = {p for p in params if p not in ("self", "model", "period")}
    unknown = sorted(set(options) - known)
    if unknown:
        raise UnknownOptionError(f"lowlevel {name!r}: unknown option(s) {', '.join(unknown)}; "
                                 f"options of {name!r}: {', '.join(sorted(known))}")
    return cls(model, period, **options)
