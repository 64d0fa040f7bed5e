"""Analytic references: a path ``r_d(t)`` and an independent heading ``phi_d(t)``, with
exact derivatives (an omnidirectional robot need not face along its path)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from qpguide import validate

__all__ = ["RefSample", "Reference", "Path", "Heading", "ConstantPoint", "StraightLine", "Circle",
           "Lemniscate", "ConstantHeading", "HeadingRate", "PathHeadingReference", "constant_pose",
           "straight_line", "circle", "lemniscate"]


class RefSample(NamedTuple):
    """One sample of a reference.

    Attributes
    ----------
    r : (2,) sequence of float
        Desired position ``r_d`` in the inertial frame [m].
    rdot : (2,) sequence of float
        Its time derivative [m/s].
    phi : float
        Desired heading ``phi_d`` [rad].
    phidot : float
        Its time derivative [rad/s].
    """

    r: tuple[float, float]
    rdot: tuple[float, float]
    phi: float
    phidot: float


Reference = Callable[[float], RefSample]
"""Anything that maps time [s] to a :class:`RefSample`."""


class Path(Protocol):
    """A planar path with exact first and second derivatives."""

    def position(self, t: float) -> tuple[float, float]: ...
    def velocity(self, t: float) -> tuple[float, float]: ...
    def acceleration(self, t: float) -> tuple[float, float]: ...


class Heading(Protocol):
    """A heading profile with exact first and second derivatives."""

    def angle(self, t: float) -> float: ...
    def rate(self, t: float) -> float: ...
    def acceleration(self, t: float) -> float: ...


@dataclass(frozen=True)
class ConstantPoint:
    """A fixed point ``point`` [m]."""

    point: tuple[float, float] = (0.0, 0.0)

    def position(self, t: float) -> tuple[float, float]:
        return self.point

    def velocity(self, t: float) -> tuple[float, float]:
        return (0.0, 0.0)

    def acceleration(self, t: float) -> tuple[float, float]:
        return (0.0, 0.0)


@dataclass(frozen=True)
class StraightLine:
    """``start + t * vel``, with ``start`` [m] and ``vel`` [m/s]."""

    start: tuple[float, float] = (0.0, 0.0)
    vel: tuple[float, float] = (0.1, 0.0)

    def position(self, t: float) -> tuple[float, float]:
        return (self.start[0] + t * self.vel[0], self.start[1] + t * self.vel[1])

    def velocity(self, t: float) -> tuple[float, float]:
        return self.vel

    def acceleration(self, t: float) -> tuple[float, float]:
        return (0.0, 0.0)


@dataclass(frozen=True)
class Circle:
    """Circle of ``radius`` [m] about ``center`` [m], travelled at ``speed`` [m/s].

    Counter-clockwise for ``speed > 0``; the path starts at angle
    ``phase`` [rad] at ``t = 0``.
    """

    radius: float = 1.0
    speed: float = 0.2
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0

    def __post_init__(self) -> None:
        validate.positive("Circle: radius", self.radius, "m")

    def _angle(self, t: float) -> float:
        return self.phase + self.speed / self.radius * t

    def position(self, t: float) -> tuple[float, float]:
        a = self._angle(t)
        return (self.center[0] + self.radius * math.cos(a),
                self.center[1] + self.radius * math.sin(a))

    def velocity(self, t: float) -> tuple[float, float]:
        a = self._angle(t)
        return (-self.speed * math.sin(a), self.speed * math.cos(a))

    def acceleration(self, t: float) -> tuple[float, float]:
        a = self._angle(t)
        k = self.speed * self.speed / self.radius
        return (-k * math.cos(a), -k * math.sin(a))


@dataclass(frozen=True)
class Lemniscate:
    """Lemniscate of Gerono: ``center + a (sin(wt), sin(wt) cos(wt))``.

    ``size`` is ``a`` [m] (half the width), ``frequency`` ``w`` [rad/s].
    """

    size: float = 1.0
    frequency: float = 0.2
    center: tuple[float, float] = (0.0, 0.0)

    def position(self, t: float) -> tuple[float, float]:
        s = math.sin(self.frequency * t)
        c = math.cos(self.frequency * t)
        return (self.center[0] + self.size * s, self.center[1] + self.size * s * c)

    def velocity(self, t: float) -> tuple[float, float]:
        w = self.frequency
        th = w * t
        return (self.size * w * math.cos(th), self.size * w * math.cos(2.0 * th))

    def acceleration(self, t: float) -> tuple[float, float]:
        w = self.frequency
        th = w * t
        return (-self.size * w * w * math.sin(th), -2.0 * self.size * w * w * math.sin(2.0 * th))


@dataclass(frozen=True)
class ConstantHeading:
    """``phi_d(t) = angle`` [rad]."""

    value: float = 0.0

    def angle(self, t: float) -> float:
        return self.value

    def rate(self, t: float) -> float:
        return 0.0

    def acceleration(self, t: float) -> float:
        return 0.0


@dataclass(frozen=True)
class HeadingRate:
    """``phi_d(t) = initial + omega * t`` [rad], ``omega`` [rad/s]."""

    initial: float = 0.0
    omega: float = 0.0

    def angle(self, t: float) -> float:
        return self.initial + self.omega * t

    def rate(self, t: float) -> float:
        return self.omega

    def acceleration(self, t: float) -> float:
        return 0.0


@dataclass(frozen=True)
class PathHeadingReference:
    """A reference made of a :class:`Path` and a :class:`Heading`; ``phi_d`` is not wrapped
    (errors are wrapped where they are formed)."""

    path: Path
    heading: Heading
    name: str = ""

    def __call__(self, t: float) -> RefSample:
        return RefSample(
            self.path.position(t), self.path.velocity(t), self.heading.angle(t),
            self.heading.rate(t)
        )

    def acceleration(self, t: float) -> tuple[tuple[float, float], float]:
        """``(rddot_d, phiddot_d)`` at ``t``."""
        return self.path.acceleration(t), self.heading.acceleration(t)


def _heading(heading: float, heading_rate: float) -> Heading:
    if heading_rate == 0.0:
        return ConstantHeading(heading)
    return HeadingRate(heading, heading_rate)


def constant_pose(point: tuple[float, float] = (0.0, 0.0), heading: float = 0.0
                  ) -> PathHeadingReference:
    """Regulation to a fixed pose; ``heading`` [rad]."""
    return PathHeadingReference(ConstantPoint(point), ConstantHeading(heading), "constant_pose")


def straight_line(start: tuple[float, float] = (0.0, 0.0),
                  velocity: tuple[float, float] = (0.1, 0.0),
                  heading: float = 0.0, heading_rate: float = 0.0) -> PathHeadingReference:
    """Straight line at constant ``velocity`` [m/s]; heading [rad], rate [rad/s]."""
    return PathHeadingReference(StraightLine(start, velocity), _heading(heading, heading_rate),
                                "straight_line")


def circle(radius: float = 1.0, speed: float = 0.2, center: tuple[float, float] = (0.0, 0.0),
           phase: float = 0.0, heading: float = 0.0, heading_rate: float = 0.0
           ) -> PathHeadingReference:
    """Circle (see :class:`Circle`) with a constant heading or a heading rate."""
    return PathHeadingReference(Circle(radius, speed, center, phase),
                                _heading(heading, heading_rate), "circle")


def lemniscate(size: float = 1.0, frequency: float = 0.2,
               center: tuple[float, float] = (0.0, 0.0), heading: float = 0.0,
               heading_rate: float = 0.0) -> PathHeadingReference:
    """Lemniscate of Gerono (see :class:`Lemniscate`)."""
    return PathHeadingReference(Lemniscate(size, frequency, center),
                                _heading(heading, heading_rate), "lemniscate")
