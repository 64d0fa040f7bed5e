"""Dynamics parameters of a robot: the ``[dynamics]`` model-file section and its arrays.

The section (``docs/method.md``, section 6) is required, through
:meth:`qpguide.Robot.require_dynamics`, by every dynamic study. Its keys are declared in
:class:`DynamicsSection` and the tables below it, with the ranges of :data:`RANGES`;
:class:`DynamicsParams` holds them as per-wheel arrays and checks the same ranges, so
parameters built in code are checked as those read from a file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Annotated, Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from qpguide import validate
from qpguide.errors import ModelError
from qpguide.schema import Floats, Num, PerWheel, Table, Vec, check_value

__all__ = ["DynamicsParams", "WheelDynamics", "MotorParams", "LowLevelSection", "parse_dynamics",
           "DynamicsSection", "GRAVITY", "RANGES"]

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
"""Plausible range of every dynamics field: ``dotted key -> (lo, hi, unit, fix)``;
``motor.inductance`` may also be 0 (quasi-static), ``motor.current_limit`` "inf" (none)."""

NUM: dict[str, Num] = {
    key: Num(*spec, zero_ok=key == "motor.inductance", inf_ok=key == "motor.current_limit")
    for key, spec in RANGES.items()}
NUM["lowlevel.pid_phase_margin"] = Num(0.0, 180.0, "deg", "a phase margin lies in (0, 180) deg",
                                       lo_open=True, hi_open=True)
"""The check of every dynamics number, by dotted key."""


def _frozen(a: Any) -> Array:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _in_range(key: str, value: Any, label: str = "") -> float:
    """``value`` of the field ``key`` of :data:`NUM`, checked (``label``: its path)."""
    return float(check_value(NUM[key], value, f"dynamics.{label or key}", ModelError))


@dataclass(frozen=True, eq=False)
class _PerWheel:
    """Per-wheel arrays of the ``[dynamics.<GROUP>]`` table: frozen, one number or one per
    wheel each, every value within :data:`RANGES`."""

    GROUP: ClassVar[str]

    def __post_init__(self) -> None:
        keys = [f.name for f in fields(self)]
        for key in keys:
            object.__setattr__(self, key, _frozen(getattr(self, key)))
        n = getattr(self, keys[0]).size
        for key in keys:
            a = getattr(self, key)
            values = a.tolist() if a.ndim else [float(a)]
            path = f"{self.GROUP}.{key}"
            if a.ndim > 1 or len(values) != n:
                raise ModelError(f"field 'dynamics.{path}': must be one number or {n} numbers "
                                 f"(one per wheel) [{RANGES[path][2]}], got {values!r}")
            uniform = len(set(values)) <= 1
            for h, v in enumerate(values[:1] if uniform else values):
                if v != math.inf or key != "current_limit":
                    _in_range(path, v, path + ("" if uniform else f"[{h}]"))


@dataclass(frozen=True, eq=False)
class WheelDynamics(_PerWheel):
    """Per-wheel mechanical parameters, referred to the wheel axle ([dynamics.wheel])."""

    GROUP = "wheel"

    spin_inertia: Array
    viscous_friction: Array
    coulomb_friction: Array


@dataclass(frozen=True, eq=False)
class MotorParams(_PerWheel):
    """Per-wheel brushed DC motor and gear, ``docs/method.md`` section 6 ([dynamics.motor]).

    ``L di/dt = u - R i - ke G qdot``, ``tau = eta G kt i``, ``|u| <= Vmax``, ``|i| <= imax``;
    all inductances zero: quasi-static motors.
    """

    GROUP = "motor"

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
        super().__post_init__()
        L = self.inductance
        if np.any(L > 0) and np.any(L == 0):
            raise ModelError(f"field 'dynamics.motor.inductance': mixes zero and non-zero values "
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


PW = float | tuple[float, ...]
"""A per-wheel value: one for every wheel, or one per wheel."""


def _wheels(key: str) -> Floats:
    return PerWheel(NUM[key])


class WheelSection(Table):
    """``[dynamics.wheel]``: per-wheel mechanical parameters, referred to the wheel axle."""

    spin_inertia: Annotated[PW, _wheels("wheel.spin_inertia")] = Field(
        description="spin inertia of the wheel (hub and rollers) about its axle, without the rotor")
    viscous_friction: Annotated[PW, _wheels("wheel.viscous_friction")] = Field(
        description="viscous friction at the wheel axle (diagonal of F)")
    coulomb_friction: Annotated[PW, _wheels("wheel.coulomb_friction")] = Field(
        0.0, description="Coulomb friction torque at the axle, regularised by coulomb_speed")


class MotorSection(Table):
    """``[dynamics.motor]``: per-wheel brushed DC motor and gear (``docs/method.md`` section 6)."""

    gear_ratio: Annotated[PW, _wheels("motor.gear_ratio")] = Field(
        description="G: motor speed = G qdot")
    gear_efficiency: Annotated[PW, _wheels("motor.gear_efficiency")] = Field(
        description="eta: tau = eta G kt i")
    torque_constant: Annotated[PW, _wheels("motor.torque_constant")] = Field(description="kt")
    back_emf_constant: Annotated[PW, _wheels("motor.back_emf_constant")] = Field(description="ke")
    resistance: Annotated[PW, _wheels("motor.resistance")] = Field(
        description="R, armature (terminal) resistance")
    inductance: Annotated[PW, _wheels("motor.inductance")] = Field(
        description="L, armature inductance; 0 for every motor means quasi-static")
    rotor_inertia: Annotated[PW, _wheels("motor.rotor_inertia")] = Field(
        description="Jm, motor rotor; reflected to the wheel as G^2 Jm")
    supply_voltage: Annotated[PW, _wheels("motor.supply_voltage")] = Field(
        description="Vmax: |u| <= Vmax")
    current_limit: Annotated[PW, _wheels("motor.current_limit")] = Field(
        math.inf, description='imax, the driver\'s current limit ("inf": none)')


class LowLevelSection(Table):
    """``[dynamics.lowlevel]``: design targets of the low-level loops (:mod:`qpguide.lowlevel`)."""

    rate: Annotated[float, NUM["lowlevel.rate"]] = Field(
        1000.0, description="low-level loop rate")
    pid_bandwidth: Annotated[float, NUM["lowlevel.pid_bandwidth"]] = Field(
        30.0, description="closed-loop -3 dB bandwidth of the wheel PID")
    pid_phase_margin: Annotated[float, NUM["lowlevel.pid_phase_margin"]] = Field(
        60.0, description="phase margin of the wheel PID loop")
    computed_torque_kd: Annotated[float, NUM["lowlevel.computed_torque_kd"]] = Field(
        30.0, description="Kd of computed torque")

    @property
    def period(self) -> float:
        """Low-level period [s]."""
        return 1.0 / self.rate


class DynamicsSection(Table):
    """``[dynamics]``: mass, inertia, friction and motors, for the dynamic plants."""

    mass: Annotated[float, NUM["mass"]] = Field(
        description="m, the whole robot including its wheels")
    yaw_inertia: Annotated[float, NUM["yaw_inertia"]] = Field(
        description="Jz about the vertical axis through the centre of mass")
    com_offset: Annotated[tuple[float, float], Vec.of(2, NUM["com_offset"])] = Field(
        (0.0, 0.0), description="centre of mass from the reference point c, body frame")
    com_height: Annotated[float, NUM["com_height"]] = Field(
        0.0, description="height of the centre of mass, for load transfer")
    mu: Annotated[float, NUM["mu"]] = Field(description="tyre-floor friction coefficient")
    coulomb_speed: Annotated[float, NUM["coulomb_speed"]] = Field(
        0.05, description="Coulomb friction is regularised as tanh(qdot / coulomb_speed)")
    wheel: WheelSection = Field(description="per-wheel mechanical parameters")
    motor: MotorSection = Field(description="per-wheel motors")
    lowlevel: LowLevelSection | None = Field(None, description="low-level design targets")


@dataclass(frozen=True, eq=False)
class DynamicsParams:
    """Everything a dynamic study needs beyond the kinematics (the [dynamics] section).

    The fields are those of :class:`DynamicsSection`, the per-wheel ones as arrays of one
    value per wheel; ``source`` is the file the parameters were read from.
    """

    mass: float
    yaw_inertia: float
    com_offset: Array
    com_height: float
    mu: float
    wheel: WheelDynamics
    motor: MotorParams
    coulomb_speed: float = 0.05
    lowlevel: LowLevelSection = field(default_factory=lambda: LowLevelSection.model_validate({}))
    source: str = "<code>"

    def __post_init__(self) -> None:
        com = np.asarray(self.com_offset, dtype=float)
        if com.shape != (2,):
            raise ModelError(f"field 'dynamics.com_offset': must have 2 components [m], got "
                             f"{com.tolist()}")
        for i, v in enumerate(com):
            _in_range("com_offset", float(v), f"com_offset[{i}]")
        object.__setattr__(self, "com_offset", _frozen(com))
        for k in ("mass", "yaw_inertia", "mu", "coulomb_speed", "com_height"):
            object.__setattr__(self, k, _in_range(k, getattr(self, k)))
        n = self.wheel.spin_inertia.size
        if self.motor.gear_ratio.size != n:
            raise ModelError(f"field 'dynamics.motor': parameters for {self.motor.gear_ratio.size} "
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


def parse_dynamics(section: DynamicsSection, n_wheels: int, source: str) -> DynamicsParams:
    """The :class:`DynamicsParams` of a validated section for ``n_wheels`` wheels, or a
    ``ModelError`` naming ``source`` and the field (a per-wheel array of another length,
    inductances zero and non-zero)."""

    def arrays(group: str, table: Table) -> dict[str, Array]:
        out = {}
        for key in type(table).model_fields:
            v = getattr(table, key)
            if isinstance(v, tuple) and len(v) != n_wheels:
                raise ModelError(f"{source}: field 'dynamics.{group}.{key}': must be one number "
                                 f"or an array of {n_wheels} numbers (one per wheel) "
                                 f"[{RANGES[f'{group}.{key}'][2]}], got {len(v)} values")
            out[key] = np.broadcast_to(np.asarray(v, dtype=float), (n_wheels,)).copy()
        return out

    top = section.model_dump(exclude={"wheel", "motor", "lowlevel"})
    try:
        return DynamicsParams(**top, wheel=WheelDynamics(**arrays("wheel", section.wheel)),
                              motor=MotorParams(**arrays("motor", section.motor)),
                              lowlevel=section.lowlevel or LowLevelSection.model_validate({}),
                              source=source)
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from None
