"""Dynamics parameters of a robot: frozen dataclasses and their model-file section.

A model file may carry a ``[dynamics]`` section (PAPER.md section 6); it is
optional for kinematic studies and required, through :func:`require_dynamics`,
by every dynamic one. Schema (every key is checked; unknown keys are
rejected; per-wheel keys take one number for every wheel or an array of N)::

    [dynamics]
    mass = 8.0                    # m, whole robot including wheels [kg]
    yaw_inertia = 0.25            # Jz about the vertical axis through the centre of mass [kg m^2]
    com_offset = [0.0, 0.0]       # centre of mass from the reference point c, body frame [m]
    com_height = 0.10             # height of the centre of mass, for load transfer [m]
    mu = 0.6                      # tyre-floor friction coefficient [-]
    coulomb_speed = 0.05          # Coulomb friction regularised as tanh(qdot / this) [rad/s]

    [dynamics.wheel]              # per wheel
    spin_inertia = 2.5e-4         # wheel (hub and rollers) about its axle [kg m^2]
    viscous_friction = 2.0e-3     # at the wheel axle [N m s/rad]
    coulomb_friction = 0.04       # at the wheel axle [N m]

    [dynamics.motor]              # per wheel
    gear_ratio = 8.0              # G: motor speed = G qdot [-]
    gear_efficiency = 0.85        # eta: tau = eta G kt i [-]
    torque_constant = 0.0302      # kt [N m/A]
    back_emf_constant = 0.0302    # ke [V s/rad]
    resistance = 0.611            # R, armature (terminal) resistance [Ohm]
    inductance = 0.119e-3         # L, armature inductance [H]; 0 means quasi-static
    rotor_inertia = 6.79e-6       # Jm, motor rotor [kg m^2]; reflected as G^2 Jm
    supply_voltage = 24.0         # Vmax: |u| <= Vmax [V]
    current_limit = 10.0          # imax: driver current limit [A]

    [dynamics.lowlevel]           # optional: design targets of the low-level loops
    rate = 1000.0                 # low-level loop rate [Hz]
    pid_bandwidth = 30.0          # closed-loop -3 dB bandwidth of the wheel PID [rad/s]
    pid_phase_margin = 60.0       # its phase margin [deg]
    computed_torque_kd = 30.0     # Kd of computed torque [1/s]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import ModelError
from qpguide.schema import Fields

__all__ = [
    "DynamicsParams",
    "WheelDynamics",
    "MotorParams",
    "LowLevelParams",
    "parse_dynamics",
    "require_dynamics",
    "SECTION",
    "GRAVITY",
]

SECTION = "dynamics"
"""Name of the model-file section and of the ``Robot.extras`` key."""

GRAVITY = 9.81
"""Standard gravity [m/s^2]."""

Array = NDArray[np.float64]


def _frozen(a: Array) -> Array:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class WheelDynamics:
    """Per-wheel mechanical parameters, referred to the wheel axle.

    Attributes
    ----------
    spin_inertia : (N,) array
        Wheel about its axle, without the rotor [kg m^2].
    viscous_friction : (N,) array
        Diagonal of ``F`` in ``I qddot + (C(w) + F) qdot = tau`` [N m s/rad].
    coulomb_friction : (N,) array
        Coulomb friction torque [N m] (regularised, see
        :attr:`DynamicsParams.coulomb_speed`).
    """

    spin_inertia: Array
    viscous_friction: Array
    coulomb_friction: Array

    def __post_init__(self) -> None:
        for k in ("spin_inertia", "viscous_friction", "coulomb_friction"):
            object.__setattr__(self, k, _frozen(getattr(self, k)))


@dataclass(frozen=True, eq=False)
class MotorParams:
    """Per-wheel brushed DC motor and gear, PAPER.md section 6.

    ``L di/dt = u - R i - ke G qdot``, ``tau = eta G kt i``, ``|u| <= Vmax``,
    ``|i| <= imax``.

    Attributes
    ----------
    gear_ratio : (N,) array
        ``G`` [-].
    gear_efficiency : (N,) array
        ``eta`` in (0, 1] [-].
    torque_constant : (N,) array
        ``kt`` [N m/A].
    back_emf_constant : (N,) array
        ``ke`` [V s/rad].
    resistance : (N,) array
        ``R`` [Ohm].
    inductance : (N,) array
        ``L`` [H]; all zero means quasi-static motors.
    rotor_inertia : (N,) array
        ``Jm`` [kg m^2].
    supply_voltage : (N,) array
        ``Vmax`` [V].
    current_limit : (N,) array
        ``imax`` [A] (``inf``: no limit).
    """

    gear_ratio: Array
    gear_efficiency: Array
    torque_constant: Array
    back_emf_constant: Array
    resistance: Array
    inductance: Array
    rotor_inertia: Array
    supply_voltage: Array
    current_limit: Array

    def __post_init__(self) -> None:
        for k in self.__dataclass_fields__:
            object.__setattr__(self, k, _frozen(getattr(self, k)))

    @property
    def torque_gain(self) -> Array:
        """``eta G kt``: wheel torque per ampere [N m/A]."""
        return self.gear_efficiency * self.gear_ratio * self.torque_constant

    @property
    def emf_gain(self) -> Array:
        """``ke G``: back-EMF per wheel speed [V s/rad]."""
        return self.back_emf_constant * self.gear_ratio

    @property
    def electrical_time_constant(self) -> Array:
        """``L / R`` [s]."""
        return self.inductance / self.resistance

    @property
    def no_load_wheel_speed(self) -> Array:
        """``Vmax / (ke G)``: wheel speed at which the back-EMF equals the supply [rad/s]."""
        return self.supply_voltage / self.emf_gain

    @property
    def reflected_inertia(self) -> Array:
        """``G^2 Jm``: rotor inertia seen at the wheel [kg m^2]."""
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def quasi_static(self) -> bool:
        """All inductances are zero."""
        return bool(np.all(self.inductance == 0.0))


@dataclass(frozen=True)
class LowLevelParams:
    """Design targets of the low-level loops (:mod:`qpguide.lowlevel`).

    Attributes
    ----------
    rate : float
        Low-level loop rate [Hz].
    pid_bandwidth : float
        Closed-loop -3 dB bandwidth of the per-wheel PID [rad/s].
    pid_phase_margin : float
        Phase margin of the per-wheel PID loop [deg], in (0, 180). Which
        margins are reachable depends on the wheel: the design
        (:func:`qpguide.lowlevel.pid.design_pid`) places the crossover with
        a PI of positive gains, whose phase lies between -90 and 0 deg, so
        less than ``180 deg`` plus the plant's phase at the crossover is
        reachable (about 99.5 deg for the Volksbot wheel at 30 rad/s); the
        design says so when a target is out of reach.
    computed_torque_kd : float
        ``Kd`` of computed torque [1/s].
    """

    rate: float = 1000.0
    pid_bandwidth: float = 30.0
    pid_phase_margin: float = 60.0
    computed_torque_kd: float = 30.0

    def __post_init__(self) -> None:
        for k in ("rate", "pid_bandwidth", "pid_phase_margin", "computed_torque_kd"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ModelError(f"field 'dynamics.lowlevel.{k}': must be finite and > 0, "
                                 f"got {v}")
        if not self.pid_phase_margin < 180.0:
            raise ModelError(f"field 'dynamics.lowlevel.pid_phase_margin': must be < 180 deg, "
                             f"got {self.pid_phase_margin} (a phase margin lies in (0, 180) "
                             "deg)")

    @property
    def period(self) -> float:
        """Low-level period [s]."""
        return 1.0 / self.rate


@dataclass(frozen=True, eq=False)
class DynamicsParams:
    """Everything a dynamic study needs beyond the kinematics.

    Attributes
    ----------
    mass : float
        ``m`` [kg], the whole robot.
    yaw_inertia : float
        ``Jz`` about the vertical axis through the centre of mass [kg m^2].
    com_offset : (2,) array
        Centre of mass from the reference point ``c``, body frame [m].
    com_height : float
        Height of the centre of mass [m] (load transfer under acceleration).
    mu : float
        Tyre-floor friction coefficient; a wheel slips when its ground force
        exceeds ``mu`` times its normal load.
    coulomb_speed : float
        Coulomb friction ``Fc sign(qdot)`` is regularised as
        ``Fc tanh(qdot / coulomb_speed)`` [rad/s].
    wheel : WheelDynamics
    motor : MotorParams
    lowlevel : LowLevelParams
    source : str
        File the parameters were read from.
    """

    mass: float
    yaw_inertia: float
    com_offset: Array
    com_height: float
    mu: float
    wheel: WheelDynamics
    motor: MotorParams
    coulomb_speed: float = 0.05
    lowlevel: LowLevelParams = field(default_factory=LowLevelParams)
    source: str = "<code>"

    def __post_init__(self) -> None:
        object.__setattr__(self, "com_offset", _frozen(self.com_offset))
        where = f"{self.source}: field 'dynamics"
        if self.com_offset.shape != (2,) or not np.all(np.isfinite(self.com_offset)):
            raise ModelError(f"{where}.com_offset': must have 2 finite components [m], got "
                             f"{self.com_offset.tolist()}")
        for k, lo in (("mass", 0.0), ("yaw_inertia", 0.0), ("mu", 0.0), ("coulomb_speed", 0.0)):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > lo):
                raise ModelError(f"{where}.{k}': must be finite and > 0, got {v}")
        if not (math.isfinite(self.com_height) and self.com_height >= 0):
            raise ModelError(f"{where}.com_height': must be finite and >= 0 [m], got "
                             f"{self.com_height}")
        n = self.wheel.spin_inertia.size
        groups = (("wheel", self.wheel, ("spin_inertia", "viscous_friction",
                                          "coulomb_friction"), False),
                  ("motor", self.motor, ("gear_ratio", "gear_efficiency", "torque_constant",
                                         "back_emf_constant", "resistance",
                                         "supply_voltage", "current_limit"), True))
        for group, obj, keys, positive in groups:
            for k in (*keys, *(("inductance", "rotor_inertia") if group == "motor" else ())):
                a = getattr(obj, k)
                strict = positive and k not in ("inductance", "rotor_inertia")
                bad = a.shape != (n,) or np.any(np.isnan(a)) or (
                    np.any(a <= 0) if strict else np.any(a < 0))
                if k != "current_limit":
                    bad = bad or not np.all(np.isfinite(a))
                if bad:
                    raise ModelError(f"{where}.{group}.{k}': must be {n} finite values "
                                     f"{'> 0' if strict else '>= 0'}, got {a.tolist()}")
        if np.any(self.motor.gear_efficiency > 1):
            raise ModelError(f"{where}.motor.gear_efficiency': must be <= 1, got "
                             f"{self.motor.gear_efficiency.tolist()}")

    @property
    def n_wheels(self) -> int:
        return int(self.wheel.spin_inertia.size)

    @property
    def wheel_inertia(self) -> Array:
        """``Iw``: wheel spin inertia plus reflected rotor inertia ``G^2 Jm`` [kg m^2]."""
        return self.wheel.spin_inertia + self.motor.reflected_inertia

    def scaled(self, mass: float = 1.0, inertia: float = 1.0, friction: float = 1.0
               ) -> DynamicsParams:
        """A copy with mass, inertias and friction scaled (model mismatch studies).

        Parameters
        ----------
        mass : float
            Factor on ``m``.
        inertia : float
            Factor on ``Jz``, the wheel spin inertias and the rotor inertias.
        friction : float
            Factor on the viscous and Coulomb friction.
        """
        for name, v in (("mass", mass), ("inertia", inertia), ("friction", friction)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} factor: must be finite and > 0, got {v}")
        w = self.wheel
        return replace(
            self,
            mass=self.mass * mass,
            yaw_inertia=self.yaw_inertia * inertia,
            wheel=WheelDynamics(w.spin_inertia * inertia, w.viscous_friction * friction,
                                w.coulomb_friction * friction),
            motor=replace(self.motor, rotor_inertia=self.motor.rotor_inertia * inertia),
        )


def _per_wheel(f: Fields, key: str, n: int, *, unit: str, positive: bool = False,
               nonnegative: bool = False, at_most_one: bool = False,
               allow_inf: bool = False, default: float | str | None = None) -> Array:
    """One number for every wheel, or an array of ``n`` numbers."""
    v = f.raw(key) if default is None else f.raw(key, default)
    if allow_inf and isinstance(v, str) and v == "inf":
        return np.full(n, math.inf)
    if isinstance(v, list):
        if len(v) != n:
            raise f.fail(key, f"must be one number or an array of {n} numbers (one per "
                         f"wheel) [{unit}], got {len(v)} values")
        vals = [f._check_number(f"{key}[{i}]", x, positive=positive, nonnegative=nonnegative,
                                unit=unit) for i, x in enumerate(v)]
    else:
        vals = [f._check_number(key, v, positive=positive, nonnegative=nonnegative,
                                unit=unit)] * n
    a = np.array(vals, dtype=float)
    if at_most_one and np.any(a > 1.0):
        raise f.fail(key, f"must be <= 1, got {a.tolist()}", "an efficiency lies in (0, 1]")
    return a


def parse_dynamics(section: Fields, top: Fields, wheels: list[Fields]) -> DynamicsParams:
    """Parse the ``[dynamics]`` section (the :data:`~qpguide.robot.loader.SECTION_PARSERS` hook).

    Parameters
    ----------
    section : Fields
        The ``[dynamics]`` table.
    top : Fields
        The whole file (unused: the section is self-contained).
    wheels : list of Fields
        The ``[[wheel]]`` tables; their number sets the length of per-wheel arrays.

    Raises
    ------
    ModelError
        Naming the file and the field.
    """
    n = len(wheels)
    f = section
    mass = f.number("mass", positive=True, unit="kg")
    yaw_inertia = f.number("yaw_inertia", positive=True, unit="kg m^2")
    com = f.vector("com_offset", 2, [0.0, 0.0], unit="m")
    com_height = f.number("com_height", 0.0, nonnegative=True, unit="m")
    mu = f.number("mu", positive=True, unit="-")
    coulomb_speed = f.number("coulomb_speed", 0.05, positive=True, unit="rad/s")

    w = f.sub("wheel")
    wheel = WheelDynamics(
        spin_inertia=_per_wheel(w, "spin_inertia", n, unit="kg m^2", nonnegative=True),
        viscous_friction=_per_wheel(w, "viscous_friction", n, unit="N m s/rad",
                                    nonnegative=True),
        coulomb_friction=_per_wheel(w, "coulomb_friction", n, unit="N m", nonnegative=True,
                                    default=0.0),
    )
    w.finish()

    m = f.sub("motor")
    motor = MotorParams(
        gear_ratio=_per_wheel(m, "gear_ratio", n, unit="-", positive=True),
        gear_efficiency=_per_wheel(m, "gear_efficiency", n, unit="-", positive=True,
                                   at_most_one=True),
        torque_constant=_per_wheel(m, "torque_constant", n, unit="N m/A", positive=True),
        back_emf_constant=_per_wheel(m, "back_emf_constant", n, unit="V s/rad", positive=True),
        resistance=_per_wheel(m, "resistance", n, unit="Ohm", positive=True),
        inductance=_per_wheel(m, "inductance", n, unit="H", nonnegative=True),
        rotor_inertia=_per_wheel(m, "rotor_inertia", n, unit="kg m^2", nonnegative=True),
        supply_voltage=_per_wheel(m, "supply_voltage", n, unit="V", positive=True),
        current_limit=_per_wheel(m, "current_limit", n, unit="A", positive=True,
                                 allow_inf=True, default="inf"),
    )
    L = motor.inductance
    if np.any(L > 0) and np.any(L == 0):
        raise m.fail("inductance", f"mixes zero and non-zero values {L.tolist()}",
                     "give every motor an inductance, or 0 for all (quasi-static)")
    m.finish()

    lowlevel = LowLevelParams()
    if f.has("lowlevel"):
        lf = f.sub("lowlevel")
        values = {
            "rate": lf.number("rate", 1000.0, positive=True, unit="Hz"),
            "pid_bandwidth": lf.number("pid_bandwidth", 30.0, positive=True, unit="rad/s"),
            "pid_phase_margin": lf.number("pid_phase_margin", 60.0, positive=True, unit="deg"),
            "computed_torque_kd": lf.number("computed_torque_kd", 30.0, positive=True,
                                            unit="1/s"),
        }
        lf.finish()
        try:
            lowlevel = LowLevelParams(**values)
        except ModelError as exc:  # name the file, as every other field does
            raise ModelError(f"{f.source}: {exc}") from None
    f.finish()
    return DynamicsParams(mass=mass, yaw_inertia=yaw_inertia, com_offset=np.array(com),
                          com_height=com_height, mu=mu, wheel=wheel, motor=motor,
                          coulomb_speed=coulomb_speed, lowlevel=lowlevel, source=f.source)


def require_dynamics(robot: object, params: DynamicsParams | None = None) -> DynamicsParams:
    """The dynamics parameters of ``robot``, or a :class:`ModelError` saying how to add them.

    Parameters
    ----------
    robot : Robot
    params : DynamicsParams, optional
        Parameters given in code instead of the robot's own: checked against
        the robot in the same way (type and number of wheels).
    """
    source = getattr(robot, "source", "<code>")
    name = getattr(robot, "name", "?")
    if params is None:
        params = getattr(robot, "extras", {}).get(SECTION)
    if params is None:
        raise ModelError(
            f"{source}: robot '{name}' has no [dynamics] section, which a dynamic study "
            "needs (add [dynamics], [dynamics.wheel] and [dynamics.motor] tables as in "
            "models/volksbot.toml, or build the robot with extras={'dynamics': "
            "DynamicsParams(...)}; kinematic studies need none)"
        )
    if not isinstance(params, DynamicsParams):
        raise ModelError(f"{source}: robot '{name}': extras['dynamics'] must be a "
                         f"DynamicsParams, got {type(params).__name__}")
    n = getattr(robot, "n_wheels", params.n_wheels)
    if params.n_wheels != n:
        raise ModelError(f"{source}: robot '{name}': the dynamics parameters are for "
                         f"{params.n_wheels} wheels, the robot has {n}")
    return params
