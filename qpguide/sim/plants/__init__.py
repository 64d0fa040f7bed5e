"""Plants: the physics a guidance law is run on, one module each (:data:`PLANTS`).

``"kinematic"``: the wheels realise every command at once; ``"dynamic"``: rigid body and
DC motors, no slip; ``"mujoco"``: contact physics, rollers that slip (imported only when
asked for). :func:`make_plant` builds one by name; :mod:`.base` says what a plant is.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from typing import Any

from qpguide.errors import OptionError, UnknownOptionError
from qpguide.robot.model import Robot
from qpguide.roles import IDEAL_PLANT
from qpguide.sim.plants.base import Plant, PlantRun

__all__ = ["PLANTS", "IDEAL_PLANT", "Plant", "PlantRun", "make_plant", "plant_class",
           "plant_options"]

PLANTS: dict[str, str] = {
    "kinematic": "qpguide.sim.plants.kinematic:KinematicPlant",
    "dynamic": "qpguide.sim.plants.dynamic:DynamicPlant",
    "mujoco": "qpguide.sim.plants.mujoco_:MujocoPlant",
}
"""Plant name -> ``"module:Class"``."""


def plant_class(name: str) -> type[Plant]:
    """The class of plant ``name`` (an :class:`OptionError` for an unknown name)."""
    if not isinstance(name, str) or name not in PLANTS:
        raise OptionError(f"plant: unknown value {name!r}; use one of {', '.join(PLANTS)}")
    module, cls = PLANTS[name].split(":")
    plant: type[Plant] = getattr(importlib.import_module(module), cls)
    return plant


def plant_options(name: str) -> tuple[str, ...]:
    """Keyword options of plant ``name``: its constructors', then those they pass on
    (:attr:`Plant.extra_options`)."""
    return _constructor_options(plant_class(name))


@functools.cache  # a class's signature does not change: inspect it once, not every run
def _constructor_options(cls: type[Plant]) -> tuple[str, ...]:
    out: list[str] = []
    for c in cls.__mro__:
        init = c.__dict__.get("__init__")
        if init is None:
            continue
        for p in inspect.signature(init).parameters.values():
            if p.name in ("self", "robot") or p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                continue
            if p.name not in out:
                out.append(p.name)
    out += [p for p in cls.extra_options if p not in out]
    return tuple(out)


def make_plant(name: str, robot: Robot, **options: Any) -> Plant:
    """Build plant ``name`` for ``robot``.

    Raises
    ------
    UnknownOptionError
        An option the plant does not have (also a ``TypeError``).
    OptionError
        Unknown plant or a bad option value.
    ModelError
        The robot lacks what the plant needs (e.g. a ``[dynamics]`` section).
    """
    cls = plant_class(name)
    known = plant_options(name)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise UnknownOptionError(_unknown_message(name, unknown, known))
    return cls(robot, **options)


def _unknown_message(name: str, unknown: list[str], known: tuple[str, ...]) -> str:
    """Which plants have the options ``name`` does not (or that none has them)."""
    elsewhere: dict[str, list[str]] = {}
    for other in PLANTS:
        if other != name:
            try:
                others = plant_options(other)
            except ImportError:  # a plant whose package is missing cannot say
                continue
            for option in unknown:
                if option in others:
                    elsewhere.setdefault(option, []).append(other)
    parts = []
    nowhere = [o for o in unknown if o not in elsewhere]
    if nowhere:
        parts.append(f"unknown option(s) {', '.join(nowhere)}")
    by_plants: dict[tuple[str, ...], list[str]] = {}
    for option, plants in elsewhere.items():
        by_plants.setdefault(tuple(plants), []).append(option)
    for owners, opts in by_plants.items():
        which = " or ".join(f"plant={p!r}" for p in owners)
        parts.append(f"{', '.join(opts)} only apply to {which}, not {name!r}")
    return (f"simulate(plant={name!r}): " + "; ".join(parts)
            + f"; the options of plant={name!r}: {', '.join(known) or 'none'}")
