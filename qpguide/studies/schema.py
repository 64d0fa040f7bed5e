"""Study files: TOML in, frozen dataclasses out, every key checked.

A study is the product of its axes (robots x references x initial conditions x plants x
controllers x priorities); :mod:`qpguide.studies.expand` turns it into runs. The keys are
declared once, in :class:`StudyFile` and the tables below it; the file-format reference
and ``qpguide schema study`` are made from them. Angles are in degrees in the file (keys
ending in ``_deg``) and in radians in the dataclasses. Random initial conditions are drawn
once per study from ``seed``, so the runs ``random000``, ... do not depend on the run order.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import ConfigDict, Field, model_validator

import qpguide.references as references
from qpguide.errors import ModelError, StudyError
from qpguide.guidance.base import PRIORITIES
from qpguide.guidance.registry import available_controllers, controller_class
from qpguide.metrics import HEADING_TOL, ORDER_MARGIN, POSITION_TOL
from qpguide.results.integrity import SERIES_KINDS as SERIES_MODES
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot
from qpguide.schema import (
    Bool,
    Check,
    Floats,
    FreeTable,
    Int,
    Num,
    OneOrMany,
    Str,
    StrList,
    Table,
    Tagged,
    Vec,
    at,
    field_error,
    one_or_many,
    problem,
    read_toml_text,
    short,
    validate_file,
)
from qpguide.sim.plants import PLANTS
from qpguide.sim.sensing import FEEDBACK
from qpguide.sim.simulate import step_count
from qpguide.tasks import position_gain

__all__ = [
    "Study",
    "StudyFile",
    "SERIES_MODES",
    "RobotSpec",
    "ControllerSpec",
    "PlantSpec",
    "ReferenceSpec",
    "InitialSpec",
    "RandomInitial",
    "REFERENCE_TYPES",
    "REFERENCE_TABLES",
    "ROBOT_REFERENCES",
    "load_study",
    "parse_study",
    "MAX_STEPS",
    "RANGES",
    "CONTROLLER_BOOLEANS",
]

MAX_STEPS = 10**6
"""Most guidance steps (``duration / dt``) of one run (some hundred MB of series)."""

RANGES: dict[str, tuple[float, float, str, str]] = {
    "duration": (1e-3, 1e6, "s", "give the simulated time in seconds"),
    "dt": (1e-4, 10.0, "s", "give the guidance period in seconds, e.g. 0.01"),
    "kr": (1e-3, 1e3, "1/s", "give the position gain in 1/s, e.g. 2"),
    "kr_entry": (-1e3, 1e3, "1/s", "give the position gain in 1/s"),
    "kphi": (1e-3, 1e3, "1/s", "give the heading gain in 1/s, e.g. 2"),
    "position_tol": (1e-9, 10.0, "m", "give the position tolerance in metres"),
    "heading_tol": (1e-9, 3.15, "rad", "give the heading tolerance in radians"),
    "order_margin": (1.0, 1e6, "-", "use 1 (only errors that start within their tolerance "
                                    "make a run trivial) or more"),
    "point": (-1e4, 1e4, "m", "give positions in metres"),
    "speed": (-100.0, 100.0, "m/s", "give speeds in m/s"),
    "length": (1e-3, 1e4, "m", "give the size in metres"),
    "frequency": (-100.0, 100.0, "rad/s", "give the frequency in rad/s"),
    "angle": (-3600.0, 3600.0, "deg", "give angles in degrees"),
    "angle_rate": (-3600.0, 3600.0, "deg/s", "give angular rates in deg/s"),
    "pose_phi": (-3600.0, 3600.0, "deg", "give the heading in degrees"),
    "position_error": (0.0, 1e3, "m", "give the error range in metres"),
    "time": (0.0, 1e6, "s", "give the sample times in seconds"),
}
"""Plausible range of every study number: ``name -> (lo, hi, unit, fix)``."""

CONTROLLER_BOOLEANS = ("traction", "decoupled", "codegen")
"""Boolean keyword options of the controllers (the controllers check them again)."""



def _r(name: str, **kw: Any) -> Num:
    return Num(*RANGES[name], **kw)


NAME = Str(pattern=r"[A-Za-z0-9_-]+",
           pattern_fix="use letters, digits, '_' and '-' only (it becomes part of file names)")
POINT = Vec.of(2, _r("point"))
Point = Annotated[tuple[float, float], POINT]
Angle = Annotated[float, _r("angle")]
AngleRate = Annotated[float, _r("angle_rate")]
Label = Annotated[str, NAME]
PRIORITY_LIST = StrList(PRIORITIES, what="priority", fix="use 'position', 'heading' or both",
                        nonempty=True)


@dataclass(frozen=True)
class ControllerName(Check):
    """A name of :func:`qpguide.available_controllers` (registered ones included)."""

    def check(self, v: Any) -> str:
        known = available_controllers()
        if not isinstance(v, str) or v not in known:
            raise problem(f"unknown controller {short(v)}", f"available: {', '.join(known)}")
        return v

    def json(self) -> dict[str, Any]:
        return {"type": "string", "enum": list(available_controllers())}


@dataclass(frozen=True)
class Gain(Check):
    """``Kr``: a number, or ``[[a, b], [b, c]]`` symmetric positive definite."""

    def check(self, v: Any) -> float | tuple[tuple[float, float], tuple[float, float]]:
        try:
            k11, k12, k22 = position_gain(v)
        except (ValueError, TypeError) as exc:
            raise problem(f"{exc}", "use a positive number or [[a, b], [b, c]] with a > 0 and "
                          "a c > b^2") from None
        if isinstance(v, int | float):
            return _r("kr").check(v)
        for loc, x in (((0, 0), k11), ((0, 1), k12), ((1, 1), k22)):
            at(_r("kr_entry"), x, *loc)
        return ((k11, k12), (k12, k22))

    def json(self) -> dict[str, Any]:
        row = {"type": "array", "items": _r("kr_entry").json(), "minItems": 2, "maxItems": 2}
        return {"anyOf": [_r("kr").json(), {"type": "array", "items": row, "minItems": 2,
                                            "maxItems": 2}], "unit": "1/s"}


@dataclass(frozen=True)
class ErrorRange(Check):
    """``[lo, hi]`` with ``0 <= lo <= hi <= upper`` (returned in radians if ``unit`` is deg)."""

    upper: float
    unit: str

    def check(self, v: Any) -> tuple[float, float]:
        lo, hi = Vec.of(2, Num(unit=self.unit)).check(v)
        if not 0.0 <= lo <= hi <= self.upper:
            raise problem(f"must be [lo, hi] with 0 <= lo <= hi <= {self.upper:g} [{self.unit}], "
                          f"got [{lo}, {hi}]")
        return (math.radians(lo), math.radians(hi)) if self.unit == "deg" else (lo, hi)

    def json(self) -> dict[str, Any]:
        one = {"type": "number", "minimum": 0, "maximum": self.upper}
        return {"type": "array", "prefixItems": [one, one], "minItems": 2, "maxItems": 2,
                "unit": self.unit}


class RobotTable(Table):
    """An entry of ``robots`` written as a table: a model file, its label and overrides."""

    file: Annotated[str, Str()] = Field(description="the model file, relative to the study")
    name: Label | None = Field(None, description="label of the robot axis (default: the "
                                                 "file's stem)")
    overrides: Annotated[dict[str, Any], FreeTable(
        "a table of dotted keys", 'use e.g. set = { "dynamics.mu" = 0.3 }')] = Field(
        default_factory=dict, alias="set",
        description='values replacing the file\'s, by dotted key, e.g. { "dynamics.mu" = 0.3 }')


NOISE = Vec((Num(0.0, math.inf, "m"), Num(0.0, math.inf, "rad")))


class PlantTable(Table):
    """An entry of ``plants`` written as a table; keys besides these are passed to
    :func:`qpguide.simulate` as options of the plant (and checked by it)."""

    model_config = ConfigDict(extra="allow", frozen=True)

    plant: Annotated[str, Str(tuple(PLANTS))] = Field(description="the plant")
    lowlevel: Annotated[str | None, Str()] = Field(
        None, description="the low-level loop of a dynamic plant (pid, computed_torque)")
    name: Label | None = Field(None, description="label of the plant axis (default: plant, or "
                                                 "plant_lowlevel)")
    controllers: Annotated[tuple[str, ...] | None, StrList()] = Field(
        None, description="labels of the [[controller]] entries run on this plant (default: "
                          "all)")
    compiled: Annotated[bool | None, Bool()] = Field(None, description="compiled plant loop")
    substeps: Annotated[int | None, Int(1, 10_000, whole=True)] = Field(
        None, description="integration substeps per guidance step")
    seed: Annotated[int | None, Int(0, 2**63 - 1, whole=True)] = Field(
        None, description="seed of the plant's noise")
    lowlevel_rate: Annotated[float | None, Num(1.0, 1e5, "Hz", "give lowlevel_rate in Hz")] = \
        Field(None, description="rate of the low-level loop")
    delay: Annotated[float | None, Num(0.0, 10.0, "s", "give delay in s")] = Field(
        None, description="delay of the pose feedback")
    camera_rate: Annotated[float | None, Num(0.1, 1e4, "Hz", "give camera_rate in Hz")] = \
        Field(None, description="rate of the camera fixes (odometry+camera feedback)")
    camera_delay: Annotated[float | None, Num(0.0, 10.0, "s", "give camera_delay in s")] = \
        Field(None, description="latency of a camera fix")
    actuation_delay: Annotated[float | None, Num(0.0, 10.0, "s",
                                                 "give actuation_delay in s")] = Field(
        None, description="delay between the guidance command and the wheels")
    start_delay: Annotated[float | None, Num(0.0, 1e6, "s", "give start_delay in s")] = Field(
        None, description="time the robot stands still before the guidance starts")
    estimate_error: Annotated[tuple[float, float, float] | None, Vec(
        (_r("point"), _r("point"), _r("angle")))] = Field(
        None, description="error of the initial pose estimate [dx m, dy m, dphi deg] "
                          "(meaningful with odometry feedback); passed on in radians")
    feedback: Annotated[str | None, Str(FEEDBACK)] = Field(
        None, description="what the guidance sees: the true pose, odometry, or odometry with "
                          "camera fixes")
    pose_noise: Annotated[tuple[float, float] | None, NOISE] = Field(
        None, description="standard deviations of the measured position and heading")
    camera_noise: Annotated[tuple[float, float] | None, NOISE] = Field(
        None, description="standard deviations of a camera fix")
    camera_gain: Annotated[float | None, Num(0.0, 1.0, lo_open=True)] = Field(
        None, description="fraction of the way the estimate moves to a camera fix")
    lowlevel_options: Annotated[dict[str, Any] | None, FreeTable(bools=("anti_windup",))] = \
        Field(None, description="options of the low-level loop (checked by it)")


class GainsTable(Table):
    """``[gains]``: the guidance gains."""

    kr: Annotated[float | tuple[tuple[float, float], tuple[float, float]], Gain()] = Field(
        2.0, description="Kr: a number or [[a, b], [b, c]] symmetric positive definite (every "
                         "entry within +-1000)")
    kphi: Annotated[float, _r("kphi")] = Field(2.0, description="Kphi")


class TolerancesTable(Table):
    """``[tolerances]``: the tolerances of the settling times."""

    position: Annotated[float, _r("position_tol")] = Field(
        POSITION_TOL, description="position tolerance")
    heading: Annotated[float, _r("heading_tol")] = Field(HEADING_TOL,
                                                         description="heading tolerance")
    order_margin: Annotated[float, _r("order_margin")] = Field(
        ORDER_MARGIN, description="a run tests the convergence order only when both errors "
                                  "start at least this many tolerances away "
                                  "(qpguide.metrics.decided_order)")


class ControllerSpec(Table):
    """``[[controller]]``: a guidance law (laws that ignore the priority run once)."""

    name: Annotated[str, ControllerName()] = Field(description="the law")
    label: Label = Field(None, description="unique label (default: name)")
    options: Annotated[dict[str, Any], FreeTable(bools=CONTROLLER_BOOLEANS)] = Field(
        default_factory=dict, description="keyword options of the law's class (its boolean "
                                          "ones true or false)")
    priorities: Annotated[tuple[str, ...], PRIORITY_LIST] = Field(
        None, description="override of the study's priorities")


class ReferenceTable(Table):
    """``[[reference]]``: a reference; its keys depend on ``type``."""

    name: Label = Field(description="label, unique")
    type: Annotated[str, Str()] = Field(description="the reference type")

    def build(self, robot: Robot | None) -> Any:
        raise NotImplementedError


class ConstantPose(ReferenceTable):
    """``type = "constant_pose"``: regulation to a fixed pose."""

    type: Annotated[str, Str(("constant_pose",))]
    point: Point = Field((0.0, 0.0), description="the position")
    heading_deg: Angle = Field(0.0, description="the heading")

    def build(self, robot: Robot | None) -> Any:
        return references.constant_pose(self.point, math.radians(self.heading_deg))


class _Heading(ReferenceTable):
    """A moving reference's heading: constant, or turning at a constant rate."""

    heading_deg: Angle = Field(0.0, description="heading at t = 0")
    heading_rate_deg: AngleRate = Field(0.0, description="heading rate")

    def heading(self) -> dict[str, float]:
        return {"heading": math.radians(self.heading_deg),
                "heading_rate": math.radians(self.heading_rate_deg)}


class StraightLine(_Heading):
    """``type = "straight_line"``: a straight line at constant velocity."""

    type: Annotated[str, Str(("straight_line",))]
    start: Point = Field((0.0, 0.0), description="position at t = 0")
    velocity: Annotated[tuple[float, float], Vec.of(2, _r("speed"))] = Field(
        (0.1, 0.0), description="velocity")

    def build(self, robot: Robot | None) -> Any:
        return references.straight_line(self.start, self.velocity, **self.heading())


class Circle(_Heading):
    """``type = "circle"``: a circle at constant speed."""

    type: Annotated[str, Str(("circle",))]
    radius: Annotated[float, _r("length")] = Field(1.0, description="radius")
    speed: Annotated[float, _r("speed")] = Field(0.2, description="speed along the circle")
    center: Point = Field((0.0, 0.0), description="centre")
    phase_deg: Angle = Field(0.0, description="angle of the start on the circle")

    def build(self, robot: Robot | None) -> Any:
        return references.circle(self.radius, self.speed, self.center,
                                 math.radians(self.phase_deg), **self.heading())


class Lemniscate(_Heading):
    """``type = "lemniscate"``: a lemniscate of Gerono."""

    type: Annotated[str, Str(("lemniscate",))]
    size: Annotated[float, _r("length")] = Field(1.0, description="half-width")
    frequency: Annotated[float, _r("frequency")] = Field(0.2, description="angular frequency")
    center: Point = Field((0.0, 0.0), description="centre")

    def build(self, robot: Robot | None) -> Any:
        return references.lemniscate(self.size, self.frequency, self.center, **self.heading())


_INLINE = ("t", "x", "y", "phi_deg")


class Samples(ReferenceTable):
    """``type = "samples"``: a sampled trajectory, from a file or from inline arrays."""

    type: Annotated[str, Str(("samples",))]
    file: Annotated[str | None, Str()] = Field(
        None, description="CSV with a header t,x,y,phi or npz with arrays t, x, y, phi (phi "
                          "in rad), relative to the study file; or the inline arrays")
    t: Annotated[tuple[float, ...] | None, Floats(_r("time"))] = Field(
        None, description="inline sample times")
    x: Annotated[tuple[float, ...] | None, Floats(_r("point"))] = Field(
        None, description="inline x")
    y: Annotated[tuple[float, ...] | None, Floats(_r("point"))] = Field(
        None, description="inline y")
    phi_deg: Annotated[tuple[float, ...] | None, Floats(_r("angle"))] = Field(
        None, description="inline heading")
    hold_last: Annotated[bool, Bool()] = Field(
        False, description="hold the last sample after the end (else a study longer than the "
                           "samples is refused)")

    @model_validator(mode="after")
    def _one_source(self) -> Samples:
        given = [k for k in _INLINE if getattr(self, k) is not None]
        if (self.file is None) == (not given):
            raise problem("give exactly one of 'file' and the inline arrays t, x, y, phi_deg",
                          "a CSV or npz file, or the four arrays", ("file",))
        if self.file is not None:
            if Path(self.file).suffix not in (".csv", ".npz"):
                raise problem(f"{self.file!r} is neither .csv nor .npz",
                              "give a CSV file with a header t,x,y,phi or an npz file", ("file",))
            return self
        for k in _INLINE:
            v = getattr(self, k)
            if v is None:
                raise problem("is missing", "inline samples need t, x, y and phi_deg", (k,))
            if self.t is not None and len(v) != len(self.t):
                raise problem(f"has {len(v)} values, t has {len(self.t)}",
                              "give one value per sample time", (k,))
        return self

    def build(self, robot: Robot | None) -> Any:
        if self.file is not None:
            return references.load_samples(Path(self.file), hold_last=self.hold_last)
        assert self.t is not None and self.x is not None and self.y is not None
        assert self.phi_deg is not None
        return references.from_samples(self.t, self.x, self.y,
                                       [math.radians(p) for p in self.phi_deg],
                                       hold_last=self.hold_last)


class Waypoints(ReferenceTable):
    """``type = "waypoints"``: the time-optimal path through waypoints, planned per robot."""

    type: Annotated[str, Str(("waypoints",))]
    points: list[Annotated[tuple[float, float, float], Vec(
        (_r("point"), _r("point"), _r("angle")))]] = Field(
        min_length=2, description="the waypoints [[x m, y m, phi deg], ...], at least 2")
    speed_fraction: Annotated[float, Num(0.0, 1.0, lo_open=True)] = Field(
        0.8, description="fraction of the robot's wheel speed limits used")
    acceleration: Annotated[float | None, Num(0.0, math.inf, "rad/s^2", lo_open=True)] = Field(
        None, description="wheel acceleration limit")
    traction: Annotated[bool, Bool()] = Field(
        False, description="use the robot's traction acceleration limit")
    hold_last: Annotated[bool, Bool()] = Field(True, description="hold the last waypoint")

    def build(self, robot: Robot | None) -> Any:
        assert robot is not None
        points = [(x, y, math.radians(p)) for x, y, p in self.points]
        return references.time_optimal(robot, points, speed_fraction=self.speed_fraction,
                                       acceleration=self.acceleration, traction=self.traction,
                                       hold_last=self.hold_last)


REFERENCE_TABLES: dict[str, type[ReferenceTable]] = {
    "constant_pose": ConstantPose, "straight_line": StraightLine, "circle": Circle,
    "lemniscate": Lemniscate, "samples": Samples, "waypoints": Waypoints}
"""The table of every reference type."""

REFERENCE_TYPES: tuple[str, ...] = tuple(REFERENCE_TABLES)
"""Reference types a study may use (functions of :mod:`qpguide.references`)."""

ROBOT_REFERENCES = ("waypoints",)
"""Reference types planned for a robot: one reference per robot of the study."""


class InitialTable(Table):
    """``[[initial]]``: a named initial pose."""

    name: Label = Field(description="label, unique")
    pose: Annotated[tuple[float, float, float], Vec(
        (_r("point"), _r("point"), _r("pose_phi")))] = Field(description="[x m, y m, phi deg]")


class RandomInitial(Table):
    """``[random_initial]``: seeded initial errors about the reference at t = 0."""

    count: Annotated[int, Int(1, 10_000, "at most 10000 random initial conditions per "
                                         "study")] = Field(description="number of samples")
    seed: Annotated[int, Int(0, 2**63 - 1)] = Field(description="seed of the draw")
    position_error: Annotated[tuple[float, float], ErrorRange(RANGES["position_error"][1],
                                                              "m")] = Field(
        description="range of |e_r(0)|; the direction is uniform")
    heading_error: Annotated[tuple[float, float], ErrorRange(180.0, "deg")] = Field(
        alias="heading_error_deg", description="range of |e_phi(0)|; the sign is uniform")

    def sample_errors(self) -> list[tuple[float, float, float]]:
        """``(e_x, e_y, e_phi)`` for every sample, in order [m, m, rad]."""
        rng = np.random.default_rng(self.seed)
        rad = rng.uniform(*self.position_error, size=self.count)
        direction = rng.uniform(-math.pi, math.pi, size=self.count)
        mag = rng.uniform(*self.heading_error, size=self.count)
        sign = np.where(rng.uniform(size=self.count) < 0.5, -1.0, 1.0)
        return [(float(r * math.cos(d)), float(r * math.sin(d)), float(s * m))
                for r, d, m, s in zip(rad, direction, mag, sign, strict=True)]

    def poses(self, ref: ReferenceSpec) -> list[InitialSpec]:
        """Initial poses ``r_d(0) - e_r``, ``phi_d(0) - e_phi`` about ``ref``."""
        s0 = ref.build()(0.0)
        width = len(str(self.count - 1))
        return [InitialSpec(f"random{k:0{max(width, 3)}d}",
                            (s0.r[0] - ex, s0.r[1] - ey, s0.phi - ephi), sample=k)
                for k, (ex, ey, ephi) in enumerate(self.sample_errors())]


class StorageTable(Table):
    """``[storage]``: what each run keeps besides its metrics."""

    series: Annotated[str, Str(SERIES_MODES)] = Field(
        "full", description='"full": every time series (the report\'s plots); "decimated": '
                            'at most 301 instants each; "none": metrics only')


class StudyFile(Table):
    """A study file."""

    name: Label = Field(description="the study's name")
    description: Annotated[str, Str()] = Field("", description="shown on the report's title "
                                                               "page")
    robots: Annotated[list[Annotated[str | RobotTable, Tagged("file", {"file": RobotTable},
                                                              Str())]],
                      OneOrMany()] = Field(
        description="model files (relative to the study), or tables")
    duration: Annotated[float, _r("duration")] = Field(
        description="simulated time, a whole number of dt")
    dt: Annotated[float, _r("dt")] = Field(0.01, description=f"guidance period; at most "
                                                              f"{MAX_STEPS} steps per run")
    priorities: Annotated[tuple[str, ...], PRIORITY_LIST] = Field(
        PRIORITIES, description="the task given priority")
    plants: Annotated[list[Annotated[str | PlantTable, Tagged(
        "plant", {"plant": PlantTable}, Str(tuple(PLANTS), what="plant"))]],
        OneOrMany()] = Field(
        ["kinematic"], description="plant names, or tables with options")
    gains: GainsTable = Field(GainsTable.model_validate({}), description="the gains")
    tolerances: TolerancesTable = Field(TolerancesTable.model_validate({}),
                                        description="tolerances of the settling times")
    controller: Annotated[list[ControllerSpec], OneOrMany()] = Field(
        description="the laws, [[controller]] tables")
    reference: Annotated[list[Annotated[ReferenceTable, Tagged("type", REFERENCE_TABLES)]],
                         OneOrMany()] = Field(
        description="the references, [[reference]] tables")
    initial: Annotated[list[InitialTable], OneOrMany()] = Field(
        default_factory=list, description="named initial poses (optional with random_initial)")
    random_initial: RandomInitial | None = Field(None, description="seeded initial errors")
    storage: StorageTable = Field(StorageTable.model_validate({}),
                                  description="what each run keeps")
    design: Annotated[dict[str, Any] | None, FreeTable(fix="use a [design] table")] = Field(
        None, description="a controller design for 'qpguide tune' (qpguide.design.schema)")


@dataclass(frozen=True)
class RobotSpec:
    """One entry of ``robots``: the model file (resolved), its label and its overrides
    (:func:`qpguide.robot.loader.apply_overrides`)."""

    name: str
    path: Path
    overrides: dict[str, Any] = field(default_factory=dict)

    def load(self) -> Robot:
        """The robot, with the overrides applied."""
        return load_robot(self.path, overrides=self.overrides)


@dataclass(frozen=True)
class PlantSpec:
    """One entry of ``plants``: the plant, its low-level loop and options.

    ``controllers``: the labels of the controllers run on it (``None``: all).
    """

    name: str
    plant: str
    lowlevel: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    controllers: tuple[str, ...] | None = None


@dataclass(frozen=True)
class ReferenceSpec:
    """One ``[[reference]]`` entry; ``params`` in file units (degrees), paths resolved;
    ``robot``: the robot a ``waypoints`` reference is planned for (:meth:`for_robot`)."""

    name: str
    type: str
    params: dict[str, Any]
    robot: RobotSpec | None = field(default=None, compare=False, repr=False)

    def for_robot(self, robot: RobotSpec) -> ReferenceSpec:
        """This reference for ``robot`` (itself unless it is planned per robot)."""
        return replace(self, robot=robot) if self.type in ROBOT_REFERENCES else self

    def build(self, robot: Robot | None = None) -> Any:
        """The reference object of :mod:`qpguide.references` (for ``robot`` if given)."""
        table = REFERENCE_TABLES[self.type].model_validate(
            {"name": self.name, "type": self.type, **self.params})
        if self.type not in ROBOT_REFERENCES:
            return table.build(robot)
        if robot is None:
            if self.robot is None:
                raise StudyError(f"reference '{self.name}': a {self.type} reference is planned "
                                 "for a robot: use build(robot) or for_robot(spec)")
            robot = self.robot.load()
        # Planning (toppra) costs a tenth of a second and its result depends on the
        # parameters and the robot only: plan once per robot object, not once per run.
        key = (json.dumps(self.params, sort_keys=True, default=str), id(robot))
        hit = _PLANNED.get(key)
        if hit is not None and hit[0] is robot:
            return hit[1]
        planned = table.build(robot)
        if len(_PLANNED) >= MAX_PLANNED:
            _PLANNED.clear()
        _PLANNED[key] = (robot, planned)  # the robot is kept, so its id is not reused
        return planned


MAX_PLANNED = 32
"""Planned references kept per process (:meth:`ReferenceSpec.build`)."""

_PLANNED: dict[tuple[str, int], tuple[Robot, Any]] = {}


@dataclass(frozen=True)
class InitialSpec:
    """An initial pose ``(x [m], y [m], phi [rad])``; ``sample``: index of a random one."""

    name: str
    pose: tuple[float, float, float]
    sample: int | None = None


@dataclass(frozen=True)
class Study:
    """A validated study file: the tables of :class:`StudyFile`, angles in radians;
    ``source`` and ``text``: the file and its text; ``controllers``: each with its label and
    priorities set (``("none",)`` for a law that ignores the priority); ``design``: the
    ``[design]`` table as written (:func:`qpguide.design.schema.parse_design` checks it)."""

    name: str
    description: str
    source: Path
    text: str
    robots: tuple[RobotSpec, ...]
    duration: float
    dt: float
    priorities: tuple[str, ...]
    plants: tuple[PlantSpec, ...]
    kr: float | tuple[tuple[float, float], tuple[float, float]]
    kphi: float
    position_tol: float
    heading_tol: float
    controllers: tuple[ControllerSpec, ...]
    references: tuple[ReferenceSpec, ...]
    initials: tuple[InitialSpec, ...]
    random_initial: RandomInitial | None
    order_margin: float = ORDER_MARGIN
    design: Mapping[str, Any] | None = None
    series: str = "full"

    @property
    def seed(self) -> int | None:
        """Seed of the random initial conditions (``None`` without them)."""
        return self.random_initial.seed if self.random_initial else None


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises
    ------
    StudyError
        Any problem of the file, naming the file, the field and the fix.
    """
    p = Path(path)
    data, text = read_toml_text(p, StudyError)
    return parse_study(data, p, text)


def parse_study(data: Mapping[str, Any], source: Path, text: str = "") -> Study:
    """:func:`load_study` of an already parsed table."""
    src = str(source)
    f: StudyFile = validate_file(StudyFile, data, src, StudyError)

    def fail(path: str, text: str, fix: str = "") -> Exception:
        return field_error(StudyError, src, path, text, fix)

    try:
        steps = step_count(f.duration, f.dt)
    except ValueError as exc:
        raise fail("dt", str(exc)) from None
    if steps > MAX_STEPS:
        raise fail("dt", f"duration {f.duration:g} s at dt = {f.dt:g} s is {steps} steps, more "
                   f"than {MAX_STEPS}", "fix: a larger dt or a shorter duration")
    robots = _robots(f, source, fail)
    priorities = tuple(dict.fromkeys(f.priorities))
    plants = _plants(f, one_or_many(data.get("plants", [])), fail)
    controllers = _controllers(f, priorities, fail)
    labels = {c.label for c in controllers}
    for i, plant in enumerate(plants):
        for j, label in enumerate(plant.controllers or ()):
            if label not in labels:
                raise fail(f"plants[{i}].controllers[{j}]", f"no controller labelled {label!r}",
                           f"use labels of [[controller]]: {', '.join(sorted(labels))}")
    refs = _references(f, source, robots, fail)
    initials = tuple(InitialSpec(i.name, (i.pose[0], i.pose[1], math.radians(i.pose[2])))
                     for i in f.initial)
    _unique("initial", [i.name for i in initials], fail)
    if not initials and f.random_initial is None:
        raise fail("initial", "is missing",
                   "add [[initial]] tables with a pose, or a [random_initial] table")
    if f.random_initial is not None and any(i.name.startswith("random") for i in initials):
        raise fail("initial", "names starting with 'random' are reserved for [random_initial] "
                   "samples", "rename the initial condition")
    return Study(name=f.name, description=f.description, source=source, text=text,
                 robots=robots, duration=f.duration, dt=f.dt, priorities=priorities,
                 plants=plants, kr=f.gains.kr, kphi=f.gains.kphi,
                 position_tol=f.tolerances.position, heading_tol=f.tolerances.heading,
                 controllers=controllers, references=refs, initials=initials,
                 random_initial=f.random_initial, order_margin=f.tolerances.order_margin,
                 design=f.design, series=f.storage.series)


def _unique(key: str, names: list[str], fail: Any) -> None:
    seen: set[str] = set()
    for i, n in enumerate(names):
        if n in seen:
            raise fail(f"{key}[{i}]", f"duplicate name {n!r}", "give every entry its own name")
        seen.add(n)


def _robots(f: StudyFile, source: Path, fail: Any) -> tuple[RobotSpec, ...]:
    if not f.robots:
        raise fail("robots", "must be a non-empty array of model files or tables, got []",
                   'use e.g. robots = ["../models/volksbot.toml"]')
    out = []
    for i, item in enumerate(f.robots):
        rel, name, overrides = (item, None, {}) if isinstance(item, str) else \
            (item.file, item.name, item.overrides)
        p = (source.parent / rel).resolve()
        if not p.is_file():
            raise fail(f"robots[{i}]", f"file {rel!r} not found (looked for {p})",
                       "paths are relative to the study file")
        spec = RobotSpec(name or p.stem, p, dict(overrides))
        try:
            spec.load()
        except ModelError as exc:
            raise fail(f"robots[{i}]", f"invalid robot model: {exc}") from None
        out.append(spec)
    if len({r.name for r in out}) != len(out):
        raise fail("robots", "two entries have the same label",
                   "the file stem (or 'name') labels the robot axis; give each its own")
    return tuple(out)


def _plants(f: StudyFile, raw: list[Any], fail: Any) -> tuple[PlantSpec, ...]:
    if not f.plants:
        raise fail("plants", "must be a non-empty array of plant names or tables, got []",
                   f"use e.g. plants = [\"kinematic\"]; plants: {', '.join(PLANTS)}")
    out = []
    for item, written in zip(f.plants, raw or ["kinematic"], strict=True):
        if isinstance(item, str):
            out.append(PlantSpec(item, item))
            continue
        default = item.plant if item.lowlevel is None else f"{item.plant}_{item.lowlevel}"
        # the options as written (they are part of every run's fingerprint), angles in rad
        options = {k: v for k, v in written.items()
                   if k not in ("name", "plant", "lowlevel", "controllers")}
        if item.estimate_error is not None:
            dx, dy, dphi = item.estimate_error
            options["estimate_error"] = (dx, dy, math.radians(dphi))
        out.append(PlantSpec(item.name or default, item.plant, item.lowlevel, options,
                             item.controllers))
    _unique("plants", [p.name for p in out], fail)
    return tuple(out)


def _controllers(f: StudyFile, priorities: tuple[str, ...], fail: Any
                 ) -> tuple[ControllerSpec, ...]:
    out = []
    for c in f.controller:
        own = tuple(dict.fromkeys(c.priorities)) if c.priorities is not None else priorities
        prios = own if controller_class(c.name).uses_priority else ("none",)
        out.append(c.model_copy(update={"label": c.label or c.name, "priorities": prios}))
    if not out:
        raise fail("controller", "is empty", "add at least one [[controller]] table")
    _unique("controller", [c.label for c in out], fail)
    return tuple(out)


def _references(f: StudyFile, source: Path, robots: tuple[RobotSpec, ...], fail: Any
                ) -> tuple[ReferenceSpec, ...]:
    out = []
    for i, table in enumerate(f.reference):
        params = table.model_dump(exclude={"name", "type"}, exclude_none=True)
        if isinstance(table, Samples) and table.file is not None:
            path = (source.parent / table.file).resolve()
            if not path.is_file():
                raise fail(f"reference[{i}].file", f"file {table.file!r} not found (looked for "
                           f"{path})", "paths are relative to the study file")
            params["file"] = str(path)
        spec = ReferenceSpec(table.name, table.type, params)
        if spec.type in ROBOT_REFERENCES and len(robots) == 1:
            spec = spec.for_robot(robots[0])
        for robot in robots if spec.type in ROBOT_REFERENCES else (None,):
            try:
                ref = spec.build(None if robot is None else robot.load())
            except (ValueError, TypeError) as exc:
                where = "" if robot is None else f" for robot '{robot.name}'"
                raise fail(f"reference[{i}].type", f"invalid reference{where}: {exc}") from None
            covered = getattr(ref, "duration", math.inf)
            if not params.get("hold_last", True) and covered < f.duration:
                what = (f"the samples of {params['file']}" if "file" in params
                        else "the inline samples")
                raise fail(f"reference[{i}]", f"{what} cover {covered:g} s, the study's "
                           f"duration is {f.duration:g} s", "set hold_last = true to hold the "
                           "last sample, or shorten duration")
        out.append(spec)
    if not out:
        raise fail("reference", "is empty", "add at least one [[reference]] table")
    _unique("reference", [r.name for r in out], fail)
    return tuple(out)
