"""Reading robot model files (TOML, SI units except angles in degrees).

The keys are declared once, in :class:`ModelFile` and the tables below it; the file-format
reference and ``qpguide schema model`` are made from them. The optional ``[dynamics]``
section becomes :attr:`Robot.dynamics` and ``[contact]`` becomes :attr:`Robot.contact`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, model_validator

from qpguide.errors import ModelError
from qpguide.robot.contact import ContactSection, parse_contact
from qpguide.robot.dynparams import DynamicsSection, parse_dynamics
from qpguide.robot.model import WHEEL_RANGES, Robot, Wheel
from qpguide.schema import (
    Num,
    OneOrMany,
    Str,
    Table,
    Vec,
    check_tree,
    problem,
    read_toml,
    validate_file,
)

__all__ = ["load_robot", "parse_robot", "apply_overrides", "ModelFile", "WheelTable"]


def _wheel(key: str, **kw: Any) -> Num:
    return Num(*WHEEL_RANGES[key], **kw)


class WheelTable(Table):
    """``[[wheel]]``: one Swedish wheel (at least 3); give ``position`` or ``polar_position``."""

    position: Annotated[tuple[float, float] | None, Vec.of(2, _wheel("position"))] = Field(
        None, description="b_h, the wheel centre in the body frame")
    polar_position: Annotated[tuple[float, float] | None, Vec(
        (_wheel("polar_distance"), _wheel("polar_angle")))] = Field(
        None, description="b_h as [distance, angle] instead of position")
    hub_axis_deg: Annotated[float, _wheel("hub_axis_deg")] = Field(
        description="direction of the hub axis n_h")
    gamma_deg: Annotated[float, _wheel("gamma_deg", interval=True)] = Field(
        description="roller angle gamma_h between rolling direction and hub axis (0: omni, "
                    "+-45: mecanum)")
    radius: Annotated[float, _wheel("radius")] = Field(description="rho_h")
    qdot_max: Annotated[float, _wheel("qdot_max")] = Field(description="wheel speed limit")

    @model_validator(mode="after")
    def _one_position(self) -> WheelTable:
        if (self.position is None) == (self.polar_position is None):
            raise problem("give exactly one of 'position' = [x, y] [m] and 'polar_position' "
                          "= [distance m, angle deg]", loc=("position",))
        return self

    def wheel(self) -> Wheel:
        if self.polar_position is not None:
            dist, ang = self.polar_position
            a = math.radians(ang)
            position = (dist * math.cos(a), dist * math.sin(a))
        else:
            assert self.position is not None
            position = self.position
        return Wheel(position=position, hub_axis_deg=self.hub_axis_deg,
                     gamma_deg=self.gamma_deg, radius=self.radius, qdot_max=self.qdot_max)


class ModelFile(Table):
    """A robot model file."""

    name: Annotated[str, Str()] = Field(description="the robot's name")
    description: Annotated[str, Str()] = Field("", description="free text")
    wheel: Annotated[list[WheelTable], OneOrMany()] = Field(
        description="the wheels, [[wheel]] tables (at least 3)")
    dynamics: DynamicsSection | None = Field(
        None, description="mass, inertia, friction, motors: needed by the dynamic plants")
    contact: ContactSection | None = Field(
        None, description="contact parameters of the contact-physics plant")


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], source: str
                    ) -> dict[str, Any]:
    """A copy of the parsed model ``data`` with dotted keys replaced.

    ``{"dynamics.mu": 0.3}`` sets ``mu`` in ``[dynamics]`` (created if absent); the result
    is validated like a file. A key whose path runs through a value that is not a table
    raises ``ModelError``.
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
        TOML model file (``docs/reference/file-formats.md``).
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
        Any problem of the file, naming the file, the field and the fix.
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
    f: ModelFile = validate_file(ModelFile, data, source, ModelError)
    n = len(f.wheel)
    return Robot(
        name=f.name,
        wheels=tuple(w.wheel() for w in f.wheel),
        description=f.description,
        source=source,
        analysis_only=analysis_only,
        dynamics=None if f.dynamics is None else parse_dynamics(f.dynamics, n, source),
        contact=None if f.contact is None else parse_contact(f.contact, source),
    )
