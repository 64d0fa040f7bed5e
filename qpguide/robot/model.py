"""The robot: its wheels, the kinematic matrices and their Lemma 1 analysis."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import ModelError, SingularRobotError
from qpguide.robot.analysis import Lemma1Analysis, analyse
from qpguide.robot.contact import ContactParams
from qpguide.robot.dynparams import DynamicsParams
from qpguide.robot.kinematics import kinematic_matrix, wheel_jacobian

__all__ = ["Wheel", "Robot", "MIN_WHEELS", "WHEEL_RANGES"]

MIN_WHEELS = 3
"""Fewer wheels than this can never satisfy C.2 (``rank M = 3``)."""

WHEEL_RANGES: dict[str, tuple[float, float, str, str]] = {
    "position": (-10.0, 10.0, "m", "give the wheel centre in metres from the reference point"),
    "polar_distance": (0.0, 10.0, "m", "give the distance in metres"),
    "polar_angle": (-360.0, 360.0, "deg", "give the angle in degrees"),
    "hub_axis_deg": (-360.0, 360.0, "deg", "give the hub axis direction in degrees"),
    "gamma_deg": (-90.0, 90.0, "deg", "roller angles are defined modulo 180 deg; use the "
                                      "equivalent value"),
    "radius": (1e-3, 2.0, "m", "give the wheel radius in metres"),
    "qdot_max": (1e-3, 1e4, "rad/s", "give the wheel speed limit in rad/s"),
}
"""Plausible range of every wheel field, ``field -> (lo, hi, unit, fix)``: values outside
are refused (a wheel radius of 5e-324 m or a speed limit of 1e12 rad/s makes the guidance
and the plants overflow or run forever)."""


@dataclass(frozen=True)
class Wheel:
    """One Swedish wheel, ``docs/method.md`` section 1 (a ``[[wheel]]`` table); every field
    has a plausible range (:data:`WHEEL_RANGES`)."""

    position: tuple[float, float]
    hub_axis_deg: float
    gamma_deg: float
    radius: float
    qdot_max: float

    def __post_init__(self) -> None:
        if len(self.position) != 2:
            raise ModelError(f"position: must have 2 components [m], got {self.position!r}")
        for i, v in enumerate(self.position):
            lo, hi, unit, fix = WHEEL_RANGES["position"]
            validate.within(f"position[{i}]", v, lo, hi, unit=unit, error=ModelError, fix=fix)
        for key in ("hub_axis_deg", "gamma_deg", "radius", "qdot_max"):
            lo, hi, unit, fix = WHEEL_RANGES[key]
            validate.within(key, getattr(self, key), lo, hi, unit=unit, error=ModelError,
                            fix=fix)

    @property
    def hub_axis(self) -> float:
        """Hub axis direction [rad]."""
        return math.radians(self.hub_axis_deg)

    @property
    def gamma(self) -> float:
        """Roller angle [rad]."""
        return math.radians(self.gamma_deg)


@dataclass(frozen=True, eq=False)
class Robot:
    """A Swedish-wheeled omnidirectional robot, from :func:`qpguide.load_robot` or from
    :class:`Wheel` objects. Construction validates the wheels and runs the Lemma 1
    analysis; a singular robot raises :class:`SingularRobotError` unless
    ``analysis_only=True`` (it can then be inspected but not controlled).

    Attributes
    ----------
    name, description : str
    wheels : tuple of Wheel
    source : str
        File the robot was read from (``"<code>"`` otherwise).
    M : (N, 3) array
        The paper's matrix, eq. (8): ``M xi = rho cos(gamma) qdot`` row-wise.
    J : (N, 3) array
        ``qdot = J xi``, ``J = diag(1 / (rho_h cos gamma_h)) M``.
    Ml, Ma : (N, 2) and (N, 1) arrays
        Translational and rotational blocks of ``M``, eqs. (9)-(10).
    Jl, Ja : (N, 2) and (N,) arrays
        The same blocks of ``J``.
    qdot_max : (N,) array
        Wheel speed limits [rad/s].
    n_wheels : int
    J_pinv : (3, N) array
        Least-squares inverse: the twist a rigid chassis takes when commanded
        wheel speeds leave ``range(J)`` (N > 3), ``J^-1`` for N = 3.
    analysis : Lemma1Analysis
    dynamics : DynamicsParams or None
        The ``[dynamics]`` section: mass, inertias, friction, motors and the
        low-level design targets; ``None`` for a kinematic-only model
        (:meth:`require_dynamics` says how to add it).
    contact : ContactParams or None
        The ``[contact]`` section for the contact-physics plant (``None``: its
        defaults); its per-wheel roller counts and wheel joints are checked
        against the wheels.
    """

    name: str
    wheels: tuple[Wheel, ...]
    description: str = ""
    source: str = "<code>"
    analysis_only: bool = False
    dynamics: DynamicsParams | None = None
    contact: ContactParams | None = None

    M: NDArray[np.float64] = field(init=False, repr=False)
    J: NDArray[np.float64] = field(init=False, repr=False)
    qdot_max: NDArray[np.float64] = field(init=False, repr=False)
    J_pinv: NDArray[np.float64] = field(init=False, repr=False)
    analysis: Lemma1Analysis = field(init=False, repr=False)

    def __post_init__(self) -> None:
        wheels = tuple(self.wheels)
        object.__setattr__(self, "wheels", wheels)
        if len(wheels) < MIN_WHEELS:
            raise ModelError(
                f"{self.source}: field 'wheel': {len(wheels)} wheel(s) given, at least "
                f"{MIN_WHEELS} are needed for rank(M) = 3 (add [[wheel]] tables)"
            )
        pos = [w.position for w in wheels]
        hubs = [w.hub_axis for w in wheels]
        gam = [w.gamma for w in wheels]
        M = kinematic_matrix(pos, hubs, gam)
        with np.errstate(all="ignore"):
            J = wheel_jacobian(M, [w.radius for w in wheels], gam)
        qmax = np.array([w.qdot_max for w in wheels])
        cosg = np.cos(np.array(gam))
        an = analyse(M, J, cosg, qmax)
        for a in (M, J, qmax):
            a.setflags(write=False)
        object.__setattr__(self, "M", M)
        object.__setattr__(self, "J", J)
        object.__setattr__(self, "qdot_max", qmax)
        object.__setattr__(self, "analysis", an)
        if self.dynamics is not None:
            self._check_dynamics(self.dynamics)
        if self.contact is not None:
            self._check_contact(self.contact)
        if an.singular:
            if not self.analysis_only:
                raise SingularRobotError(
                    f"{self.source}: robot '{self.name}' is singular (Lemma 1): "
                    + "; ".join(an.problems())
                    + ". Fix the model, or load it with analysis_only=True to inspect it"
                )
            pinv = np.full((3, len(wheels)), np.nan)
        else:
            pinv = np.linalg.pinv(J)
        pinv.setflags(write=False)
        object.__setattr__(self, "J_pinv", pinv)

    @classmethod
    def from_wheels(
        cls, name: str, wheels: Sequence[Wheel], description: str = "", **kwargs: Any
    ) -> Robot:
        """Build a robot in code (same validation as a model file)."""
        return cls(name=name, wheels=tuple(wheels), description=description, **kwargs)

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    @property
    def Ml(self) -> NDArray[np.float64]:
        return self.M[:, :2]

    @property
    def Ma(self) -> NDArray[np.float64]:
        return self.M[:, 2:3]

    @property
    def Jl(self) -> NDArray[np.float64]:
        return self.J[:, :2]

    @property
    def Ja(self) -> NDArray[np.float64]:
        return self.J[:, 2]

    @property
    def singular(self) -> bool:
        return self.analysis.singular

    def require_regular(self) -> None:
        """Raise :class:`SingularRobotError` if the robot cannot be controlled."""
        if self.singular:
            raise SingularRobotError(
                f"{self.source}: robot '{self.name}' was loaded for analysis only and is "
                f"singular: {'; '.join(self.analysis.problems())}"
            )

    def require_dynamics(self, params: DynamicsParams | None = None) -> DynamicsParams:
        """The dynamics parameters, or a :class:`ModelError` saying how to add them.

        Parameters
        ----------
        params : DynamicsParams, optional
            Parameters given in code instead of the robot's own: checked
            against the robot in the same way (number of wheels).
        """
        p = self.dynamics if params is None else params
        if p is None:
            raise ModelError(
                f"{self.source}: robot '{self.name}' has no [dynamics] section, which a dynamic "
                "plant needs (add [dynamics], [dynamics.wheel] and [dynamics.motor] tables as in "
                "models/volksbot.toml, or build the robot with dynamics=DynamicsParams(...); "
                "kinematic studies need none)")
        return self._check_dynamics(p)

    def _check_contact(self, c: Any) -> None:
        """Raise unless ``c`` is a :class:`ContactParams` for this robot's wheels."""
        where = f"{self.source}: robot '{self.name}'"
        if not isinstance(c, ContactParams):
            raise ModelError(f"{where}: contact parameters must be a ContactParams, got "
                             f"{type(c).__name__}")
        n = len(self.wheels)
        if len(c.rollers) not in (0, 1, n):
            raise ModelError(f"{where}: field 'contact.rollers': {len(c.rollers)} numbers for "
                             f"{n} wheels (give one number for every wheel, or one per wheel)")
        if c.wheel_joints and len(c.wheel_joints) != n:
            raise ModelError(f"{where}: field 'contact.wheel_joints': names "
                             f"{len(c.wheel_joints)} joints for {n} wheels (name one hinge "
                             "joint per wheel, in order)")

    def _check_dynamics(self, p: Any) -> DynamicsParams:
        """``p`` if it is a :class:`DynamicsParams` for this robot's wheels, else a ModelError."""
        if not isinstance(p, DynamicsParams):
            raise ModelError(f"{self.source}: robot '{self.name}': dynamics parameters must be "
                             f"a DynamicsParams, got {type(p).__name__}")
        if p.n_wheels != len(self.wheels):
            raise ModelError(f"{self.source}: robot '{self.name}': the dynamics parameters are "
                             f"for {p.n_wheels} wheels, the robot has {len(self.wheels)}")
        return p

    def twist_from_wheel_speeds(self, qdot: NDArray[np.float64]) -> NDArray[np.float64]:
        """Body twist realised by wheel speeds ``qdot``: for N > 3 a command outside
        ``range(J)`` makes the wheels fight, and a rigid chassis on slipping wheels moves
        with the least-squares twist."""
        return self.J_pinv @ qdot

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, n_wheels={self.n_wheels}, source={self.source!r})"
