"""The ``[contact]`` section of a model file: contact parameters of the contact-physics plant.

Optional; :mod:`qpguide.sim.plants.mujoco_` uses the defaults when it is absent. A detailed
model of your own (``mjcf``, ``wheel_joints``, ``chassis_body``) may replace the generated
one. MuJoCo takes the larger of the two friction coefficients of a contact; the plant's
traction ratio is measured against that coefficient.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field

from qpguide import validate
from qpguide.errors import ModelError
from qpguide.schema import Int, Num, PerWheel, Str, StrList, Table, Vec, check_value

__all__ = ["ContactParams", "ContactSection", "parse_contact", "friction_coefficient",
           "DEFAULT_ROLLERS"]

DEFAULT_ROLLERS = 12
"""Rollers per wheel when the model file does not say."""

MAX_FRICTION = 10.0
"""Largest friction coefficient accepted [-]."""

ROLLERS = Int(3, 64, whole=True)
FRICTION = Num(0.0, MAX_FRICTION, "-", lo_open=True)
TIMESTEP = Num(1e-5, 0.01, "s", "MuJoCo needs small steps for stiff contacts", interval=True)
TIME_CONSTANT = Num(0.0, 1.0, "s", "MuJoCo needs at least twice the timestep", interval=True)
DAMPING_RATIO = Num(0.0, 10.0, "-", lo_open=True)
IMPEDANCE = Vec((Num(0.0, 1.0, lo_open=True, hi_open=True),
                 Num(0.0, 1.0, lo_open=True, hi_open=True), Num(0.0, 0.1, "m", lo_open=True)))
ROLLER_DAMPING = Num(0.0, 1.0, "N m s/rad",
                     "give the roller's axle friction in N m s/rad, e.g. 1e-5")


def _check(check: Any, key: str, value: Any) -> Any:
    return check_value(check, value, f"contact.{key}", ModelError)


def friction_coefficient(name: str, value: Any, *, error: type[Exception] = ModelError) -> float:
    """A friction coefficient in ``(0, MAX_FRICTION]``, or ``error("<name>: ...")``."""
    return validate.number(name, value, unit="-", lo=0.0, hi=MAX_FRICTION, lo_open=True,
                           error=error)


@dataclass(frozen=True)
class ContactParams:
    """The ``[contact]`` section (:class:`ContactSection`), ``mjcf`` resolved.

    ``roller_friction``, ``floor_friction``: ``None`` for the robot's ``dynamics.mu``;
    ``rollers``: one count for every wheel, one per wheel, or none (the default).
    """

    rollers: tuple[int, ...] = ()
    roller_friction: float | None = None
    floor_friction: float | None = None
    time_constant: float = 0.005
    damping_ratio: float = 1.0
    impedance: tuple[float, float, float] = (0.9, 0.95, 0.001)
    timestep: float = 0.001
    roller_damping: float = 1e-5
    mjcf: Path | None = None
    wheel_joints: tuple[str, ...] = field(default=())
    chassis_body: str | None = None

    def __post_init__(self) -> None:
        rollers = tuple(self.rollers)
        one = len(rollers) == 1
        object.__setattr__(self, "rollers", tuple(
            _check(ROLLERS, "rollers" if one else f"rollers[{h}]", n)
            for h, n in enumerate(rollers)))
        for key in ("roller_friction", "floor_friction"):
            if getattr(self, key) is not None:
                _check(FRICTION, key, getattr(self, key))
        _check(TIMESTEP, "timestep", self.timestep)
        validate.number("field 'contact.time_constant'", self.time_constant, unit="s",
                        lo=2.0 * self.timestep, hi=1.0, error=ModelError,
                        fix=TIME_CONSTANT.fix)
        _check(DAMPING_RATIO, "damping_ratio", self.damping_ratio)
        _check(IMPEDANCE, "impedance", list(self.impedance))
        _check(ROLLER_DAMPING, "roller_damping", self.roller_damping)
        if self.mjcf is None and (self.wheel_joints or self.chassis_body):
            raise ModelError("field 'contact.wheel_joints': only with 'mjcf' (a model of your "
                             "own)")
        if self.mjcf is not None and not self.wheel_joints:
            raise ModelError("field 'contact.wheel_joints': is missing (with 'mjcf', name the "
                             "wheel hinge joints of your model, in [[wheel]] order)")

    def rollers_per_wheel(self, n_wheels: int) -> tuple[int, ...]:
        """Rollers of each of ``n_wheels`` wheels."""
        if not self.rollers:
            return (DEFAULT_ROLLERS,) * n_wheels
        if len(self.rollers) == 1:
            return self.rollers * n_wheels
        return self.rollers

    def friction(self, mu: float) -> tuple[float, float]:
        """``(roller, floor)`` friction coefficients with ``mu`` as the default."""
        return (mu if self.roller_friction is None else self.roller_friction,
                mu if self.floor_friction is None else self.floor_friction)


class ContactSection(Table):
    """``[contact]``: contact parameters of the contact-physics plant (MuJoCo)."""

    rollers: Annotated[int | tuple[int, ...], PerWheel(ROLLERS)] = Field(
        DEFAULT_ROLLERS, description="passive rollers per wheel (one number, or one per wheel)")
    roller_friction: Annotated[float | None, FRICTION] = Field(
        None, description="roller (tyre) friction coefficient; default dynamics.mu")
    floor_friction: Annotated[float | None, FRICTION] = Field(
        None, description="floor friction coefficient; default dynamics.mu")
    time_constant: Annotated[float, TIME_CONSTANT] = Field(
        0.005, description="contact stiffness: MuJoCo's solref time constant, at least "
                           "twice timestep")
    damping_ratio: Annotated[float, DAMPING_RATIO] = Field(
        1.0, description="contact damping: MuJoCo's solref damping ratio")
    impedance: Annotated[tuple[float, float, float], IMPEDANCE] = Field(
        (0.9, 0.95, 0.001), description="MuJoCo's solimp: d0, dwidth [-] and width [m]")
    timestep: Annotated[float, TIMESTEP] = Field(
        0.001, description="physics step; divides the low-level period")
    roller_damping: Annotated[float, ROLLER_DAMPING] = Field(
        1e-5, description="viscous friction of a roller on its axle")
    mjcf: Annotated[str | None, Str()] = Field(
        None, description="an MJCF model of your own instead of the generated one (path "
                          "relative to the model file)")
    wheel_joints: Annotated[tuple[str, ...], StrList()] = Field(
        (), description="with mjcf: its wheel hinge joints, in [[wheel]] order")
    chassis_body: Annotated[str | None, Str()] = Field(
        None, description="with mjcf: its chassis body (default: the body of its free joint)")


def parse_contact(section: ContactSection, source: str) -> ContactParams:
    """The :class:`ContactParams` of a validated section (``mjcf`` relative to ``source``)."""
    kw = section.model_dump(exclude_unset=True)
    if isinstance(kw.get("rollers"), int):
        kw["rollers"] = (kw["rollers"],)
    if "mjcf" in kw:
        path = Path(source).parent / kw["mjcf"]
        if not path.is_file():
            raise ModelError(f"{source}: field 'contact.mjcf': file {str(path)!r} not found "
                             "(give the path of your MJCF file relative to the model file)")
        kw["mjcf"] = path
    try:
        return ContactParams(**kw)
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from None
