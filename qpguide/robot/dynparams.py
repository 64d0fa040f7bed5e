"""Dynamics parameters of a robot: frozen dataclasses and their model-file section.

A model file may carry a ``[dynamics]`` section (``docs/method.md``, section 6);
it is optional for kinematic studies and required, through
:meth:`qpguide.Robot.require_dynamics`, by every dynamic one. Schema (every
key is checked; unknown keys are rejected; per-wheel keys take one number for
every wheel or an array of N)::

    [dynamics]
    mass = 8.0                    # m, whole robot including wheels [kg], 0.1..1e4 kg
    yaw_inertia = 0.25            # Jz about the vertical axis through the centre of mass
                                  #   [kg m^2], 1e-5..1e5 kg m^2
    com_offset = [0.0, 0.0]       # centre of mass from the reference point c, body frame [m],
                                  #   each -10..10 m
    com_height = 0.10             # height of the centre of mass, for load transfer [m], 0..10 m
    mu = 0.6                      # tyre-floor friction coefficient [-], 0.001..10
    coulomb_speed = 0.05          # Coulomb friction regularised as tanh(qdot / this) [rad/s],
                                  #   1e-4..100 rad/s

    [dynamics.wheel]              # per wheel
    spin_inertia = 2.5e-4         # wheel (hub and rollers) about its axle [kg m^2], 0..100
    viscous_friction = 2.0e-3     # at the wheel axle [N m s/rad], 0..1000 N m s/rad
    coulomb_friction = 0.04       # at the wheel axle [N m], 0..1000 N m

    [dynamics.motor]              # per wheel
    gear_ratio = 8.0              # G: motor speed = G qdot [-], 0.1..1e4
    gear_efficiency = 0.85        # eta: tau = eta G kt i [-], 0.01..1
    torque_constant = 0.0302      # kt [N m/A], 1e-4..10 N m/A
    back_emf_constant = 0.0302    # ke [V s/rad], 1e-4..10 V s/rad
    resistance = 0.611            # R, armature (terminal) resistance [Ohm], 1e-4..1000 Ohm
    inductance = 0.119e-3         # L, armature inductance [H], 1e-7..1 H; 0 means quasi-static
    rotor_inertia = 6.79e-6       # Jm, motor rotor [kg m^2], 0..1; reflected as G^2 Jm
    supply_voltage = 24.0         # Vmax: |u| <= Vmax [V], 0.1..1000 V
    current_limit = 10.0          # imax: driver current limit [A], 0.001..1e4 A or "inf"

    [dynamics.lowlevel]           # optional: design targets of the low-level loops
    rate = 1000.0                 # low-level loop rate [Hz], 1..1e5 Hz (100 kHz)
    pid_bandwidth = 30.0          # closed-loop -3 dB bandwidth of the wheel PID [rad/s],
                                  #   0.01..1e5 rad/s
    pid_phase_margin = 60.0       # its phase margin [deg], in (0, 180) deg
    computed_torque_kd = 30.0     # Kd of computed torque [1/s], 0.01..1e5 1/s

Every number has a plausible range (beside it above; :data:`RANGES`): a value
outside is refused naming the file, the field, the range and the fix (a
friction or torque constant of 1e12, or a loop rate of 1e12 Hz, would make a
simulation overflow or run for ever).

Validation lives in one place: the dataclasses check every range in their
``__post_init__`` (so parameters built in code are checked exactly as those
read from a file); the parser only checks types and the number of per-wheel
values, and prefixes the file name to every message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import ModelError
from qpguide.schema import Fields, apply

__all__ = [
    "DynamicsParams",
    "WheelDynamics",
    "MotorParams",
    "LowLevelParams",
    "parse_dynamics",
    "SECTION",
    "GRAVITY",
    "RANGES",
]

SECTION = "dynamics"
"""Name of the model-file section."""

GRAVITY = 9.81
"""Standard gravity [m/s^2]."""

Array = NDArray[np.float64]

RANGES: dict[str, tuple[float, float, str, str]] = {
    # [dynamics]
    "mass": (0.1, 1e4, "kg", "give the mass of the whole robot in kg"),
    "yaw_inertia": (1e-5, 1e5, "kg m^2", "give the yaw inertia in kg m^2"),
    "com_offset": (-10.0, 10.0, "m", "give the centre of mass offset in metres"),
    "com_height": (0.0, 10.0, "m", "give the centre of mass height in metres"),
    "mu": (1e-3, 10.0, "-", "a friction coefficient is a plain number, e.g. 0.6"),
    "coulomb_speed": (1e-4, 100.0, "rad/s", "give the regularisation speed in rad/s, e.g. "
                                            "0.05"),
    # [dynamics.wheel]
    "wheel.spin_inertia": (0.0, 100.0, "kg m^2", "give the wheel inertia in kg m^2"),
    "wheel.viscous_friction": (0.0, 1e3, "N m s/rad", "give the viscous friction in N m s/rad"),
    "wheel.coulomb_friction": (0.0, 1e3, "N m", "give the Coulomb friction torque in N m"),
    # [dynamics.motor]
    "motor.gear_ratio": (0.1, 1e4, "-", "give the gear ratio G as a plain number, e.g. 8"),
    "motor.gear_efficiency": (0.01, 1.0, "-", "an efficiency lies in (0, 1]"),
    "motor.torque_constant": (1e-4, 10.0, "N m/A", "give the torque constant in N m/A"),
    "motor.back_emf_constant": (1e-4, 10.0, "V s/rad", "give the back-EMF constant in V s/rad"),
    "motor.resistance": (1e-4, 1e3, "Ohm", "give the armature resistance in Ohm"),
    "motor.inductance": (1e-7, 1.0, "H", "give the armature inductance in H, or 0 for all "
                                         "motors (quasi-static)"),
    "motor.rotor_inertia": (0.0, 1.0, "kg m^2", "give the rotor inertia in kg m^2"),
    "motor.supply_voltage": (0.1, 1e3, "V", "give the supply voltage in V"),
    "motor.current_limit": (1e-3, 1e4, "A", 'give the current limit in A, or "inf" for none'),
    # [dynamics.lowlevel]
    "lowlevel.rate": (1.0, 1e5, "Hz", "give the loop rate in Hz, at most 100 kHz"),
    "lowlevel.pid_bandwidth": (1e-2, 1e5, "rad/s", "give the closed-loop bandwidth in rad/s"),
    "lowlevel.computed_torque_kd": (1e-2, 1e5, "1/s", "give Kd in 1/s"),
}
"""Plausible range of every dynamics field: ``dotted key -> (lo, hi, unit, fix)``.

``motor.inductance`` may also be 0 (quasi-static) and ``motor.current_limit``
infinite (no limit); ``lowlevel.pid_phase_margin`` lies in (0, 180) deg.
"""


def _frozen(a: Any) -> Array:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _field(path: str) -> str:
    return f"field 'dynamics.{path}'"


def _in_range(key: str, value: Any, *, label: str | None = None) -> float:
    """``value`` of the field ``key`` of :data:`RANGES`, checked against its range."""
    lo, hi, unit, fix = RANGES[key]
    return validate.within(_field(label or key), value, lo, hi, unit=unit, error=ModelError,
                           fix=fix, zero_ok=key == "motor.inductance")


def _check_per_wheel(group: str, obj: Any, n: int, keys: Any) -> None:
    """Check the per-wheel arrays ``keys`` of ``obj``: ``n`` values each within :data:`RANGES`."""
    for key in keys:
        a = getattr(obj, key)
        values = a.tolist() if a.ndim else [float(a)]
        if a.ndim > 1 or len(values) != n:
            raise ModelError(f"{_field(f'{group}.{key}')}: must be one number or {n} numbers "
                             f"(one per wheel) [{RANGES[f'{group}.{key}'][2]}], got {values!r}")
        uniform = len(set(values)) <= 1
        for h, v in enumerate(values):
            if key == "current_limit" and v == math.inf:
                continue
            label = f"{group}.{key}" if uniform else f"{group}.{key}[{h}]"
            _in_range(f"{group}.{key}", v, label=label)
            if uniform:
                break


@dataclass(frozen=True, eq=False)
class WheelDynamics:
    """Per-wheel mechanical parameters, referred to the wheel axle.

    Attributes
    ----------
    spin_inertia : (N,) array
        Wheel about its axle, without the rotor [kg m^2], 0 to 100.
    viscous_friction : (N,) array
        Diagonal of ``F`` in ``I qddot + (C(w) + F) qdot = tau`` [N m s/rad], 0 to 1000.
    coulomb_friction : (N,) array
        Coulomb friction torque [N m], 0 to 1000 (regularised, see
        :attr:`DynamicsParams.coulomb_speed`).
    """

    spin_inertia: Array
    viscous_friction: Array
    coulomb_friction: Array

    RULES = ("spin_inertia", "viscous_friction", "coulomb_friction")

    def __post_init__(self) -> None:
        for k in self.RULES:
            object.__setattr__(self, k, _frozen(getattr(self, k)))
        _check_per_wheel("wheel", self, self.spin_inertia.size, self.RULES)


@dataclass(frozen=True, eq=False)
class MotorParams:
    """Per-wheel brushed DC motor and gear, ``docs/method.md`` section 6.

    ``L di/dt = u - R i - ke G qdot``, ``tau = eta G kt i``, ``|u| <= Vmax``,
    ``|i| <= imax``.

    Attributes
    ----------
    gear_ratio : (N,) array
        ``G`` [-], 0.1 to 1e4.
    gear_efficiency : (N,) array
        ``eta`` [-], 0.01 to 1.
    torque_constant : (N,) array
        ``kt`` [N m/A], 1e-4 to 10.
    back_emf_constant : (N,) array
        ``ke`` [V s/rad], 1e-4 to 10.
    resistance : (N,) array
        ``R`` [Ohm], 1e-4 to 1000.
    inductance : (N,) array
        ``L`` [H], 1e-7 to 1, or 0; all zero means quasi-static motors (no mixing).
    rotor_inertia : (N,) array
        ``Jm`` [kg m^2], 0 to 1.
    supply_voltage : (N,) array
        ``Vmax`` [V], 0.1 to 1000.
    current_limit : (N,) array
        ``imax`` [A], 1e-3 to 1e4 (``inf``: no limit).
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

    RULES = ("gear_ratio", "gear_efficiency", "torque_constant", "back_emf_constant",
             "resistance", "inductance", "rotor_inertia", "supply_voltage", "current_limit")

    def __post_init__(self) -> None:
        for k in self.RULES:
            object.__setattr__(self, k, _frozen(getattr(self, k)))
        n = self.gear_ratio.size
        _check_per_wheel("motor", self, n, self.RULES)
        if np.any(self.gear_efficiency > 1):
            raise ModelError(f"{_field('motor.gear_efficiency')}: must be <= 1, got "
                             f"{self.gear_efficiency.tolist()} (an efficiency lies in (0, 1])")
        L = self.inductance
        if np.any(L > 0) and np.any(L == 0):
            raise ModelError(f"{_field('motor.inductance')}: mixes zero and non-zero values "
                             f"{L.tolist()} (give every motor an inductance, or 0 for all: "
                             "quasi-static)")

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
        Low-level loop rate [Hz], 1 Hz to 100 kHz.
    pid_bandwidth : float
        Closed-loop -3 dB bandwidth of the per-wheel PID [rad/s], 0.01 to 1e5.
    pid_phase_margin : float
        Phase margin of the per-wheel PID loop [deg], in (0, 180). Which
        margins are reachable depends on the wheel: the design
        (:func:`qpguide.lowlevel.pid_design.design_pid`) places the
        crossover with a PI of positive gains, whose phase lies between -90
        and 0 deg, so less than ``180 deg`` plus the plant's phase at the
        crossover is reachable (about 99.5 deg for the Volksbot wheel at
        30 rad/s); the design says so when a target is out of reach.
    computed_torque_kd : float
        ``Kd`` of computed torque [1/s], 0.01 to 1e5.
    """

    rate: float = 1000.0
    pid_bandwidth: float = 30.0
    pid_phase_margin: float = 60.0
    computed_torque_kd: float = 30.0

    def __post_init__(self) -> None:
        for k in ("rate", "pid_bandwidth", "computed_torque_kd"):
            _in_range(f"lowlevel.{k}", getattr(self, k))
        validate.number(_field("lowlevel.pid_phase_margin"), self.pid_phase_margin, unit="deg",
                        lo=0.0, hi=180.0, lo_open=True, hi_open=True, error=ModelError,
                        fix="a phase margin lies in (0, 180) deg")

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
        ``m`` [kg], the whole robot, 0.1 kg to 10 t.
    yaw_inertia : float
        ``Jz`` about the vertical axis through the centre of mass [kg m^2], 1e-5 to 1e5.
    com_offset : (2,) array
        Centre of mass from the reference point ``c``, body frame [m], each within +-10 m.
    com_height : float
        Height of the centre of mass [m], 0 to 10 m (load transfer under acceleration).
    mu : float
        Tyre-floor friction coefficient, 0.001 to 10; a wheel slips when its ground
        force exceeds ``mu`` times its normal load.
    coulomb_speed : float
        Coulomb friction ``Fc sign(qdot)`` is regularised as
        ``Fc tanh(qdot / coulomb_speed)`` [rad/s], 1e-4 to 100.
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
        com = np.asarray(self.com_offset, dtype=float)
        if com.shape != (2,):
            raise ModelError(f"{_field('com_offset')}: must have 2 components [m], got "
                             f"{com.tolist()}")
        for i, v in enumerate(com):
            _in_range("com_offset", float(v), label=f"com_offset[{i}]")
        object.__setattr__(self, "com_offset", _frozen(com))
        for k in ("mass", "yaw_inertia", "mu", "coulomb_speed", "com_height"):
            object.__setattr__(self, k, _in_range(k, getattr(self, k)))
        n = self.wheel.spin_inertia.size
        if self.motor.gear_ratio.size != n:
            raise ModelError(f"{_field('motor')}: parameters for {self.motor.gear_ratio.size} "
                             f"wheels, the wheel section has {n}")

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
            validate.positive(f"{name} factor", v, "-")
        w = self.wheel
        return replace(
            self,
            mass=self.mass * mass,
            yaw_inertia=self.yaw_inertia * inertia,
            wheel=WheelDynamics(w.spin_inertia * inertia, w.viscous_friction * friction,
                                w.coulomb_friction * friction),
            motor=replace(self.motor, rotor_inertia=self.motor.rotor_inertia * inertia),
        )


def _per_wheel(f: Fields, key: str, n: int, *, unit: str, default: Any = None) -> Any:
    """The raw value of a per-wheel key: one number (any type checks later) or ``n`` of them."""
    v = f.raw(key) if default is None else f.raw(key, default)
    if isinstance(v, str) and v == "inf":
        return math.inf
    if isinstance(v, list) and len(v) != n:
        raise f.fail(key, f"must be one number or an array of {n} numbers (one per wheel) "
                     f"[{unit}], got {len(v)} values")
    if isinstance(v, list):
        return [f.check_number(f"{key}[{i}]", x, unit=unit) for i, x in enumerate(v)]
    return f.check_number(key, v, unit=unit)


def parse_dynamics(section: Fields, n_wheels: int) -> DynamicsParams:
    """Parse the ``[dynamics]`` section of a model file.

    Parameters
    ----------
    section : Fields
        The ``[dynamics]`` table.
    n_wheels : int
        Number of ``[[wheel]]`` tables: the length of per-wheel arrays.

    Raises
    ------
    ModelError
        Naming the file and the field.
    """
    n = n_wheels
    f = section
    top: dict[str, Any] = {
        "mass": f.number("mass", unit="kg"),
        "yaw_inertia": f.number("yaw_inertia", unit="kg m^2"),
        "com_offset": np.array(f.vector("com_offset", 2, [0.0, 0.0], unit="m")),
        "com_height": f.number("com_height", 0.0, unit="m"),
        "mu": f.number("mu", unit="-"),
        "coulomb_speed": f.number("coulomb_speed", 0.05, unit="rad/s"),
    }
    w = f.sub("wheel")
    wheel_raw = {"spin_inertia": _per_wheel(w, "spin_inertia", n, unit="kg m^2"),
                 "viscous_friction": _per_wheel(w, "viscous_friction", n, unit="N m s/rad"),
                 "coulomb_friction": _per_wheel(w, "coulomb_friction", n, unit="N m",
                                                default=0.0)}
    w.finish()
    m = f.sub("motor")
    motor_units = {"gear_ratio": "-", "gear_efficiency": "-", "torque_constant": "N m/A",
                   "back_emf_constant": "V s/rad", "resistance": "Ohm", "inductance": "H",
                   "rotor_inertia": "kg m^2", "supply_voltage": "V"}
    motor_raw = {k: _per_wheel(m, k, n, unit=u) for k, u in motor_units.items()}
    motor_raw["current_limit"] = _per_wheel(m, "current_limit", n, unit="A", default="inf")
    m.finish()
    low: dict[str, float] = {}
    if f.has("lowlevel"):
        lf = f.sub("lowlevel")
        low = {k: lf.number(k, d, unit=u) for k, d, u in (
            ("rate", 1000.0, "Hz"), ("pid_bandwidth", 30.0, "rad/s"),
            ("pid_phase_margin", 60.0, "deg"), ("computed_torque_kd", 30.0, "1/s"))}
        lf.finish()
    f.finish()

    def build() -> DynamicsParams:
        def arr(v: Any) -> Array:
            return np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()

        wheel = WheelDynamics(**{k: arr(v) for k, v in wheel_raw.items()})
        motor = MotorParams(**{k: arr(v) for k, v in motor_raw.items()})
        return DynamicsParams(**top, wheel=wheel, motor=motor, lowlevel=LowLevelParams(**low),
                              source=f.source)

    return apply(build, f.source, ModelError)
