"""Reading robot model files (TOML, SI units except angles in degrees).

Schema (every key is checked; unknown keys are rejected)::

    name = "volksbot"                 # required
    description = "..."               # optional
    [[wheel]]                         # at least 3
    position = [0.0, 0.25]            # b_h [m], each -10..10 m, or instead:
    polar_position = [0.25, 90.0]     # b_h as [distance 0..10 m, angle -360..360 deg]
    hub_axis_deg = 90.0               # n_h direction [deg], -360..360 deg
    gamma_deg = 0.0                   # roller angle [deg], -90..90 deg
    radius = 0.05                     # rho_h [m], 0.001..2 m
    qdot_max = 8.7                    # wheel speed limit [rad/s], 0.001..1e4 rad/s

Every number has a plausible range (above, and in the docstrings of
:mod:`qpguide.robot.dynparams` and :mod:`qpguide.robot.contact`); a value
outside is refused naming the file, the field, the range and the fix, e.g.
``models/x.toml: field 'wheel[0].radius': 5e-324 m is outside 0.001..2 m (fix:
give the wheel radius in metres)``. The file must be UTF-8 TOML, nested at most
:data:`qpguide.schema.MAX_DEPTH` levels, with integers within 64 bits.

Optional sections: ``[dynamics]`` (:mod:`qpguide.robot.dynparams`), which
becomes :attr:`Robot.dynamics`, and ``[contact]`` (:mod:`qpguide.robot.contact`),
which becomes :attr:`Robot.contact`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qpguide.errors import ModelError
from qpguide.robot.contact import SECTION as CONTACT
from qpguide.robot.contact import ContactParams, parse_contact
from qpguide.robot.dynparams import SECTION as DYNAMICS
from qpguide.robot.dynparams import DynamicsParams, parse_dynamics
from qpguide.robot.model import WHEEL_RANGES, Robot, Wheel
from qpguide.schema import Fields, check_tree, read_toml

__all__ = ["load_robot", "parse_robot", "apply_overrides"]


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], source: str
                    ) -> dict[str, Any]:
    """A copy of the parsed model ``data`` with dotted keys replaced.

    ``{"dynamics.mu": 0.3, "contact.rollers": 24}`` sets ``mu`` in the
    ``[dynamics]`` table and ``rollers`` in ``[contact]`` (created if absent).
    The result is validated like a file, so a misspelt key is refused by the
    parser (naming it).

    Raises
    ------
    ModelError
        A key whose path runs through a value that is not a table.
    """
    check_tree(dict(overrides), f"{source}: override", ModelError)
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        parts = str(key).split(".")
        table = out
        for i, part in enumerate(parts[:-1]):
            nxt = table.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ModelError(f"{source}: override {key!r}: '{'.'.join(parts[:i + 1])}' is "
                                 "not a table (use dotted keys of tables, e.g. 'dynamics.mu')")
            table = nxt
        table[parts[-1]] = value
    return out


def load_robot(path: str | Path, *, analysis_only: bool = False,
               overrides: Mapping[str, Any] | None = None) -> Robot:
    """Load and validate a robot model file.

    Parameters
    ----------
    path : str or Path
        TOML model file (see the module docstring for the schema).
    analysis_only : bool
        Accept a robot that violates Lemma 1, for inspection (``qpguide
        check-model``); such a robot is refused by every controller.
    overrides : mapping, optional
        Values replacing those of the file, by dotted key
        (:func:`apply_overrides`), e.g. ``{"dynamics.mu": 0.3}``.

    Returns
    -------
    Robot

    Raises
    ------
    ModelError
        Malformed file: unknown, missing or mistyped key, non-physical value;
        the message names the file and the field.
    SingularRobotError
        The robot violates C.1 or C.2 of Lemma 1 and ``analysis_only`` is false.
    """
    source = str(path)
    data = read_toml(path, ModelError)
    if overrides:
        data = apply_overrides(data, overrides, source)
    return parse_robot(data, source, analysis_only=analysis_only)


def parse_robot(data: dict[str, Any], source: str, *, analysis_only: bool = False) -> Robot:
    """Validate an already parsed model table (see :func:`load_robot`)."""
    top = Fields(data, source, "", ModelError)
    name = top.string("name")
    description = top.string("description", "")
    wheel_fields = top.table_list("wheel")
    wheels = [_parse_wheel(wf) for wf in wheel_fields]
    dynamics: DynamicsParams | None = None
    if top.has(DYNAMICS):
        dynamics = parse_dynamics(top.sub(DYNAMICS), len(wheel_fields))
    contact: ContactParams | None = None
    if top.has(CONTACT):
        contact = parse_contact(top.sub(CONTACT), len(wheel_fields), source)
    for wf in wheel_fields:
        wf.finish()
    top.finish()
    return Robot(
        name=name,
        wheels=tuple(wheels),
        description=description,
        source=source,
        analysis_only=analysis_only,
        dynamics=dynamics,
        contact=contact,
    )


def _parse_wheel(f: Fields) -> Wheel:
    if f.has("position") == f.has("polar_position"):
        raise f.fail("position", "give exactly one of 'position' = [x, y] [m] and "
                     "'polar_position' = [distance m, angle deg]")
    def rng(key: str) -> dict[str, Any]:
        lo, hi, unit, fix = WHEEL_RANGES[key]
        return {"within": (lo, hi), "unit": unit, "fix": fix}

    if f.has("position"):
        position = f.vector("position", 2, **rng("position"))
    else:
        dist, ang = f.vector("polar_position", 2, unit="m, deg")
        if dist < 0:
            raise f.fail("polar_position", f"distance must be >= 0 [m], got {dist}")
        dist = f.check_number("polar_position[0]", dist, **rng("polar_distance"))
        ang = f.check_number("polar_position[1]", ang, **rng("polar_angle"))
        a = math.radians(ang)
        position = (dist * math.cos(a), dist * math.sin(a))
    hub = f.number("hub_axis_deg", **rng("hub_axis_deg"))
    gamma = f.number("gamma_deg", unit="deg")
    if not -90.0 <= gamma <= 90.0:
        raise f.fail("gamma_deg", f"must lie in [-90, 90] deg, got {gamma}",
                     "roller angles are defined modulo 180 deg; use the equivalent value")
    radius = f.number("radius", **rng("radius"))
    qdot_max = f.number("qdot_max", **rng("qdot_max"))
    return Wheel(position=(position[0], position[1]), hub_axis_deg=hub, gamma_deg=gamma,
                 radius=radius, qdot_max=qdot_max)
