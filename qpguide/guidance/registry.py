"""One registry of guidance laws: ``make_controller(name, robot, ...)``."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from numpy.typing import ArrayLike

from qpguide.guidance.base import GuidanceLaw
from qpguide.robot.model import Robot

__all__ = ["make_controller", "register", "available_controllers", "controller_class"]

_REGISTRY: dict[str, Callable[[], type[GuidanceLaw]]] = {}


def register(name: str, loader: Callable[[], type[GuidanceLaw]]) -> None:
    """Register a controller class under ``name``.

    ``loader`` returns the class; it is called on first use, so a controller
    whose optional dependency is missing costs nothing until asked for.
    """
    _REGISTRY[name] = loader


def available_controllers() -> tuple[str, ...]:
    """Names accepted by :func:`make_controller`."""
    return tuple(_REGISTRY)


def controller_class(name: str) -> type[GuidanceLaw]:
    """The class registered under ``name``."""
    try:
        loader = _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown controller {name!r}; available: {', '.join(_REGISTRY)}"
        ) from None
    return loader()


def make_controller(name: str, robot: Robot, priority: str = "position",
                    kr: float | ArrayLike = 2.0, kphi: float = 2.0,
                    **options: Any) -> GuidanceLaw:
    """Build a guidance law.

    Parameters
    ----------
    name : str
        ``"unsaturated"`` (eq. (26)), ``"clip"`` (per-wheel clipping),
        ``"scale"`` (uniform scaling), ``"sigma"`` (the paper's law,
        eqs. (31)-(34)), and further laws as registered (see
        :func:`available_controllers`).
    robot : Robot
        A regular robot.
    priority : {"position", "heading"}
    kr : float or (2, 2) array_like
        ``Kr``, scalar or symmetric positive definite [1/s].
    kphi : float
        ``Kphi`` [1/s].
    **options
        Controller-specific options; an unknown option raises ``TypeError``
        (an ignored, misspelt option would silently change results).
    """
    cls = controller_class(name)
    params = inspect.signature(cls.__init__).parameters
    known = {p for p in params if p not in ("self", "robot", "priority", "kr", "kphi")}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(
            f"make_controller({name!r}): unknown option(s) {', '.join(unknown)}; "
            f"options of {name!r}: {', '.join(sorted(known)) or 'none'}"
        )
    return cls(robot, priority=priority, kr=kr, kphi=kphi, **options)


def _sigma() -> type[GuidanceLaw]:
    from qpguide.guidance.sigma_law import SigmaGuidance
    return SigmaGuidance


def _unsaturated() -> type[GuidanceLaw]:
    from qpguide.guidance.baselines import UnsaturatedGuidance
    return UnsaturatedGuidance


def _clip() -> type[GuidanceLaw]:
    from qpguide.guidance.baselines import ClipGuidance
    return ClipGuidance


def _scale() -> type[GuidanceLaw]:
    from qpguide.guidance.baselines import ScaleGuidance
    return ScaleGuidance


register("unsaturated", _unsaturated)
register("clip", _clip)
register("scale", _scale)
register("sigma", _sigma)


def _exact() -> type[GuidanceLaw]:
    from qpguide.guidance.exact import ExactGuidance
    return ExactGuidance


register("exact", _exact)


def _lexqp() -> type[GuidanceLaw]:
    from qpguide.guidance.lexqp import LexQPGuidance
    return LexQPGuidance


register("lexqp", _lexqp)


def _mpc() -> type[GuidanceLaw]:
    from qpguide.guidance.mpc import MPCGuidance
    return MPCGuidance


register("mpc", _mpc)
