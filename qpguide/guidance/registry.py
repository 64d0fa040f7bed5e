"""One registry of guidance laws: ``make_controller(name, robot, ...)``.

The built-in laws are listed by module path and class name and imported on first
use; no law imports this module. Research code adds its own with :func:`register`.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from typing import Any

from numpy.typing import ArrayLike

from qpguide.errors import OptionError, UnknownOptionError
from qpguide.guidance.base import GuidanceLaw
from qpguide.robot.model import Robot
from qpguide.roles import PAPER_LAW

__all__ = ["make_controller", "register", "available_controllers", "controller_class",
           "controller_options", "batch_options", "BUILTIN_CONTROLLERS", "PAPER_LAW"]

BUILTIN_CONTROLLERS: dict[str, str] = {
    "unsaturated": "qpguide.guidance.baselines:UnsaturatedGuidance",
    "clip": "qpguide.guidance.baselines:ClipGuidance",
    "scale": "qpguide.guidance.baselines:ScaleGuidance",
    "sigma": "qpguide.guidance.sigma_law:SigmaGuidance",
    "exact": "qpguide.guidance.exact:ExactGuidance",
    "lexqp": "qpguide.guidance.lexqp.controller:LexQPGuidance",
    "mpc": "qpguide.guidance.mpc.controller:MPCGuidance",
}
"""The laws qpguide ships: name -> ``"module:Class"`` (their parts in the studies:
:mod:`qpguide.roles`)."""

_REGISTERED: dict[str, Callable[[], type[GuidanceLaw]]] = {}


def register(name: str, loader: Callable[[], type[GuidanceLaw]]) -> None:
    """Register a controller class under ``name`` (research code's own laws; a built-in
    law's name raises :class:`~qpguide.errors.OptionError`); ``loader`` returns the class
    when it is used."""
    if name in BUILTIN_CONTROLLERS:
        raise OptionError(f"register: {name!r} is a built-in controller; choose another name")
    _REGISTERED[name] = loader


def available_controllers() -> tuple[str, ...]:
    """Names accepted by :func:`make_controller`."""
    return (*BUILTIN_CONTROLLERS, *_REGISTERED)


def controller_class(name: str) -> type[GuidanceLaw]:
    """The class registered under ``name`` (:class:`~qpguide.errors.OptionError` if none)."""
    if name in BUILTIN_CONTROLLERS:
        module, cls = BUILTIN_CONTROLLERS[name].split(":")
        law: type[GuidanceLaw] = getattr(importlib.import_module(module), cls)
        return law
    if name in _REGISTERED:
        return _REGISTERED[name]()
    raise OptionError(f"unknown controller {name!r}; available: "
                      f"{', '.join(available_controllers())}")


def batch_options(name: str) -> tuple[str, ...] | None:
    """The options a batch of controller ``name`` may set per run, or ``None`` if the law
    has no batched form (:meth:`~qpguide.guidance.base.GuidanceLaw.batched_options`)."""
    return controller_class(name).batched_options()


def controller_options(name: str) -> tuple[str, ...]:
    """Keyword options of controller ``name`` beyond ``priority``, ``kr`` and ``kphi``."""
    return _options_of(controller_class(name))


def _options_of(cls: type[GuidanceLaw]) -> tuple[str, ...]:
    params = inspect.signature(cls.__init__).parameters
    return tuple(p for p in params if p not in ("self", "robot", "priority", "kr", "kphi"))


def make_controller(name: str, robot: Robot, priority: str = "position",
                    kr: float | ArrayLike = 2.0, kphi: float = 2.0,
                    **options: Any) -> GuidanceLaw:
    """Build a guidance law.

    Parameters
    ----------
    name : str
        ``"unsaturated"`` (eq. (26)), ``"clip"`` (per-wheel clipping),
        ``"scale"`` (uniform scaling), ``"sigma"`` (the paper's law,
        eqs. (31)-(34)), ``"exact"``, ``"lexqp"``, ``"mpc"``, and further
        laws as registered (see :func:`available_controllers`).
    robot : Robot
        A regular robot.
    priority : {"position", "heading"}
    kr : float or (2, 2) array_like
        ``Kr``, scalar or symmetric positive definite [1/s].
    kphi : float
        ``Kphi`` [1/s].
    **options
        Controller-specific options (those :meth:`GuidanceLaw.describe` reports).

    Raises
    ------
    UnknownOptionError
        An option the law does not have (also a ``TypeError``).
    OptionError
        Unknown controller or a bad option value.
    """
    cls = controller_class(name)
    known = _options_of(cls)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise UnknownOptionError(
            f"make_controller({name!r}): unknown option(s) {', '.join(unknown)}; "
            f"options of {name!r}: {', '.join(sorted(known)) or 'none'}")
    return cls(robot, priority=priority, kr=kr, kphi=kphi, **options)
