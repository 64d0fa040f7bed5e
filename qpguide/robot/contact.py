"""Contact parameters of a robot for the contact-physics plant: the ``[contact]`` section.

Optional in a model file; :mod:`qpguide.sim.plants.mujoco_` uses the defaults
below when it is absent. Schema (every key is checked; unknown keys are
rejected)::

    [contact]
    rollers = 12                  # passive rollers per wheel (one number, or one per wheel), 3-64
    roller_friction = 0.6         # roller (tyre) friction coefficient [-], (0, 10];
                                  #   default dynamics.mu
    floor_friction = 0.6          # floor friction coefficient [-], (0, 10]; default dynamics.mu
    time_constant = 0.005         # contact stiffness: MuJoCo's solref time constant [s],
                                  #   2 timestep..1 s
    damping_ratio = 1.0           # contact damping: MuJoCo's solref damping ratio [-], (0, 10]
    impedance = [0.9, 0.95, 0.001] # MuJoCo's solimp: d0, dwidth [-] in (0, 1) and
                                  #   width [m] in (0, 0.1]
    timestep = 0.001              # physics step [s], 1e-5..0.01 s; divides the low-level period
    roller_damping = 1e-5         # viscous friction of a roller on its axle [N m s/rad], 0..1
    # A detailed model of your own instead of the generated one (paths relative to this file):
    # mjcf = "my_robot.xml"
    # wheel_joints = ["wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr"]   # in [[wheel]] order
    # chassis_body = "base"       # default: the body of the model's free joint

MuJoCo takes the larger of the two friction coefficients of a contact; the
plant's traction ratio is measured against that coefficient.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpguide import validate
from qpguide.errors import ModelError
from qpguide.schema import Fields

__all__ = ["ContactParams", "parse_contact", "friction_coefficient", "SECTION",
           "DEFAULT_ROLLERS"]

SECTION = "contact"
"""Name of the model-file section."""

DEFAULT_ROLLERS = 12
"""Rollers per wheel when the model file does not say."""

MIN_ROLLERS, MAX_ROLLERS = 3, 64


MAX_FRICTION = 10.0
"""Largest friction coefficient accepted [-]."""

MAX_ROLLER_DAMPING = 1.0
"""Largest viscous friction of a roller on its axle accepted [N m s/rad]."""


def _field(key: str) -> str:
    return f"field 'contact.{key}'"


def friction_coefficient(name: str, value: Any, *, error: type[Exception] = ModelError) -> float:
    """A friction coefficient: a number in ``(0, MAX_FRICTION]`` [-].

    Parameters
    ----------
    name : str
        The field or option, first word of the message.
    value : object
    error : type
        Exception class raised (an option of a plant raises ``OptionError``).
    """
    return validate.number(name, value, unit="-", lo=0.0, hi=MAX_FRICTION, lo_open=True,
                           error=error)


@dataclass(frozen=True)
class ContactParams:
    """The ``[contact]`` section (module docstring).

    Attributes
    ----------
    rollers : tuple of int
        Passive rollers per wheel.
    roller_friction, floor_friction : float or None
        Friction coefficients [-]; ``None``: the robot's ``dynamics.mu``.
    time_constant : float
        Contact time constant [s] (MuJoCo ``solref[0]``); at least twice ``timestep``.
    damping_ratio : float
        Contact damping ratio [-] (MuJoCo ``solref[1]``).
    impedance : (float, float, float)
        MuJoCo ``solimp``: ``d0``, ``dwidth`` in (0, 1) and ``width`` [m].
    timestep : float
        Physics step [s].
    roller_damping : float
        Viscous friction of each roller on its axle [N m s/rad].
    mjcf : Path or None
        A user's MJCF file replacing the generated model.
    wheel_joints : tuple of str
        Names of its wheel hinge joints, in ``[[wheel]]`` order.
    chassis_body : str or None
        Its chassis body (default: the body of its free joint).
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
            validate.integer(_field("rollers" if one else f"rollers[{h}]"), n,
                             minimum=MIN_ROLLERS, maximum=MAX_ROLLERS, error=ModelError)
            for h, n in enumerate(rollers)))
        for key in ("roller_friction", "floor_friction"):
            v = getattr(self, key)
            if v is not None:
                friction_coefficient(_field(key), v)
        validate.number(_field("timestep"), self.timestep, unit="s", lo=1e-5, hi=0.01,
                        error=ModelError, fix="MuJoCo needs small steps for stiff contacts")
        validate.number(_field("time_constant"), self.time_constant, unit="s",
                        lo=2.0 * self.timestep, hi=1.0, error=ModelError,
                        fix="MuJoCo needs at least twice the timestep")
        validate.number(_field("damping_ratio"), self.damping_ratio, unit="-", lo=0.0,
                        hi=10.0, lo_open=True, error=ModelError)
        if len(self.impedance) != 3:
            raise ModelError(f"{_field('impedance')}: must be [d0, dwidth, width], got "
                             f"{list(self.impedance)}")
        d0, dw, width = self.impedance
        for i, v in enumerate((d0, dw)):
            validate.number(_field(f"impedance[{i}]"), v, lo=0.0, hi=1.0, lo_open=True,
                            hi_open=True, error=ModelError)
        validate.number(_field("impedance[2]"), width, unit="m", lo=0.0, hi=0.1, lo_open=True,
                        error=ModelError)
        validate.within(_field("roller_damping"), self.roller_damping, 0.0, MAX_ROLLER_DAMPING,
                        unit="N m s/rad", error=ModelError,
                        fix="give the roller's axle friction in N m s/rad, e.g. 1e-5")
        if self.mjcf is None and (self.wheel_joints or self.chassis_body):
            raise ModelError(f"{_field('wheel_joints')}: only with 'mjcf' (a model of your own)")
        if self.mjcf is not None and not self.wheel_joints:
            raise ModelError(f"{_field('wheel_joints')}: is missing (with 'mjcf', name the "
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


def parse_contact(section: Fields, n_wheels: int, source: str) -> ContactParams:
    """Parse the ``[contact]`` section of a model file (paths relative to ``source``).

    Raises
    ------
    ModelError
        Naming the file and the field.
    """
    f = section
    kw: dict[str, object] = {}
    if f.has("rollers"):
        raw = f.raw("rollers")
        items = raw if isinstance(raw, list) else [raw]
        if isinstance(raw, list) and len(raw) != n_wheels:
            raise f.fail("rollers", f"must be one number or {n_wheels} numbers (one per wheel), "
                         f"got {len(raw)}")
        kw["rollers"] = tuple(items)  # checked by ContactParams
    for key, unit in (("roller_friction", "-"), ("floor_friction", "-"),
                      ("time_constant", "s"), ("damping_ratio", "-"), ("timestep", "s"),
                      ("roller_damping", "N m s/rad")):
        if f.has(key):
            kw[key] = f.number(key, unit=unit)
    if f.has("impedance"):
        kw["impedance"] = f.vector("impedance", 3, unit="-, -, m")
    if f.has("mjcf"):
        path = Path(source).parent / f.string("mjcf")
        if not path.is_file():
            raise f.fail("mjcf", f"file {str(path)!r} not found",
                         "give the path of your MJCF file relative to the model file")
        kw["mjcf"] = path
    if f.has("wheel_joints"):
        names = f.string_list("wheel_joints")
        if len(names) != n_wheels:
            raise f.fail("wheel_joints", f"names {len(names)} joints, the model has {n_wheels} "
                         "[[wheel]] tables", "name one hinge joint per wheel, in order")
        kw["wheel_joints"] = tuple(names)
    if f.has("chassis_body"):
        kw["chassis_body"] = f.string("chassis_body")
    f.finish()
    try:
        return ContactParams(**kw)  # type: ignore[arg-type]
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from None

