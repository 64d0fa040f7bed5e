"""Study files: TOML in, frozen dataclasses out, every key checked.

A study is the product of its axes (robots x references x initial
conditions x plants x controllers x priorities); :mod:`qpguide.studies.expand`
turns it into runs. Paths are relative to the study file. Angles are in
degrees in the file and in radians in the dataclasses. Unknown keys are
rejected and every error names the file, the field and the fix.

Schema::

    name = "paper_fig4"              # required; letters, digits, '_' and '-'
    description = "..."              # optional, shown on the report's title page
    robots = ["../models/volksbot.toml"]   # one or more robot model files, or tables:
    # robots = [{ file = "../models/volksbot.toml", name = "volksbot_mu03",
    #             set = { "dynamics.mu" = 0.3 } }]
    #   name: label of the robot axis (default: the file's stem)
    #   set: values replacing the file's, by dotted key (e.g. "dynamics.mu", "contact.rollers")
    duration = 30.0                  # simulated time [s], 0.001..1e6 s, a whole number of dt
    dt = 0.01                        # guidance period [s], 1e-4..10 s; at most MAX_STEPS
                                     # (10^6) steps of dt per run
    priorities = ["position", "heading"]   # default: both
    plants = ["kinematic"]           # names of qpguide.sim.PLANTS, or tables:
    # plants = [{ name = "dyn_pid", plant = "dynamic", lowlevel = "pid", <option> = ... }]
    #   name: label of the plant axis (default: plant, or plant_lowlevel)
    #   controllers: labels of the [[controller]] entries run on this plant (default: all)
    #   every other key is passed to qpguide.simulate(plant=..., lowlevel=..., **options);
    #   the options known here are checked here too (PLANT_OPTION_RANGES): compiled
    #   (true/false), substeps (1..10000), seed (integer >= 0), lowlevel_rate (1..1e5 Hz),
    #   delay and camera_delay (0..10 s), camera_rate (0.1..1e4 Hz),
    #   lowlevel_options.anti_windup (true/false)

    [gains]                          # optional
    kr = 2.0                         # Kr [1/s]: scalar or [[a, b], [b, c]] SPD; 0.001..1000
                                     # (every entry of the matrix within +-1000)
    kphi = 2.0                       # Kphi [1/s], 0.001..1000

    [tolerances]                     # optional; for settling times
    position = 0.01                  # [m], 1e-9..10 m
    heading = 0.01                   # [rad], 1e-9..3.15 rad
    order_margin = 10.0              # a run tests the convergence order only when both
                                     # errors start at least this many tolerances away
                                     # (qpguide.metrics.decided_order; 1..1e6)

    [[controller]]                   # one or more
    name = "sigma"                   # any of qpguide.available_controllers()
    label = "sigma"                  # optional, unique; default: name
    options = {}                     # keyword options of the controller class; the
                                     # boolean ones (traction, decoupled, codegen) must be
                                     # true or false
    priorities = ["position"]        # optional override of the study's priorities
    # laws whose class has uses_priority = False (the baselines) run once.

    [[reference]]                    # one or more
    name = "circle"                  # label, unique
    type = "circle"                  # constant_pose | straight_line | circle | lemniscate
    # parameters by type (defaults in brackets); ranges: points (point, start, center)
    # within +-1e4 m, velocity components and speed within +-100 m/s, radius and size
    # 0.001..1e4 m, frequency within +-100 rad/s, angles within +-3600 deg and angular
    # rates within +-3600 deg/s:
    #   constant_pose: point [0, 0] m, heading_deg [0]
    #   straight_line: start [0, 0] m, velocity [0.1, 0] m/s, heading_deg [0],
    #                  heading_rate_deg [0] deg/s
    #   circle:        radius [1] m, speed [0.2] m/s, center [0, 0] m, phase_deg [0],
    #                  heading_deg [0], heading_rate_deg [0] deg/s
    #   lemniscate:    size [1] m, frequency [0.2] rad/s, center [0, 0] m,
    #                  heading_deg [0], heading_rate_deg [0] deg/s

    [[initial]]                      # named initial poses (optional if random_initial)
    name = "paper"
    pose = [-1.0, -1.0, 90.0]        # x [m], y [m] within +-1e4 m, phi [deg] within +-3600

    [random_initial]                 # optional: seeded initial errors about r_d(0), phi_d(0)
    count = 100                      # 1..10000
    seed = 1                         # 0..2^63-1
    position_error = [0.5, 2.0]      # |e_r| range [m], within 0..1000 m; direction uniform
    heading_error_deg = [0.0, 180.0] # |e_phi| range [deg], within 0..180 deg; sign uniform

    [storage]                        # optional: what each run keeps besides its metrics
    series = "full"                  # "full" (default): every time series, for the report's
                                     # plots; "decimated": every series at most 301 instants
                                     # (metrics from the full run); "none": metrics only

    [design]                         # optional: a controller design for 'qpguide tune';
                                     # its keys are documented and checked in
                                     # qpguide.design.schema

Every number has a plausible range (above): a value outside is refused naming
the file, the field, the range and the fix. Booleans are TOML booleans
(``compiled = "no"`` is an error, not true). The file is read as UTF-8.

Random initial conditions are drawn once per study from ``seed`` (the same
errors about every reference), so they are part of the study, not of the
run order: the runs ``random000``, ``random001``, ... are the same however
the study is executed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import qpguide.references as references
from qpguide import validate
from qpguide.errors import ModelError, StudyError
from qpguide.guidance.base import PRIORITIES
from qpguide.guidance.registry import available_controllers, controller_class
from qpguide.metrics import HEADING_TOL, ORDER_MARGIN, POSITION_TOL
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot
from qpguide.schema import Fields, read_toml_text
from qpguide.sim.plants import PLANTS
from qpguide.sim.simulate import step_count
from qpguide.tasks import position_gain

__all__ = [
    "Study",
    "SERIES_MODES",
    "RobotSpec",
    "ControllerSpec",
    "PlantSpec",
    "ReferenceSpec",
    "InitialSpec",
    "RandomInitial",
    "REFERENCE_TYPES",
    "load_study",
    "parse_study",
    "MAX_STEPS",
    "RANGES",
    "PLANT_OPTION_RANGES",
    "CONTROLLER_BOOLEANS",
]

MAX_STEPS = 10**6
"""Most guidance steps (``duration / dt``) of one run: a run records a few dozen numbers per
step, so 10^6 steps are some hundred MB; more would exhaust the memory."""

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
}
"""Plausible range of every study number: ``name -> (lo, hi, unit, fix)``."""

# Reference parameter -> its range in RANGES.
_REF_RANGE = {"point": "point", "start": "point", "center": "point", "velocity": "speed",
              "speed": "speed", "radius": "length", "size": "length",
              "frequency": "frequency", "heading_deg": "angle", "phase_deg": "angle",
              "heading_rate_deg": "angle_rate"}

PLANT_OPTION_RANGES: dict[str, tuple[str, float, float, str]] = {
    "compiled": ("bool", 0, 0, ""),
    "substeps": ("int", 1, 10_000, "-"),
    "seed": ("int", 0, 2**63 - 1, "-"),
    "lowlevel_rate": ("number", 1.0, 1e5, "Hz"),
    "delay": ("number", 0.0, 10.0, "s"),
    "camera_rate": ("number", 0.1, 1e4, "Hz"),
    "camera_delay": ("number", 0.0, 10.0, "s"),
}
"""Plant options checked at the study file (the plants check them again):
``option -> (kind, lo, hi, unit)``; other options are checked by the plant."""

LOWLEVEL_BOOLEANS = ("anti_windup",)
"""Boolean keys of a plant's ``lowlevel_options``."""

CONTROLLER_BOOLEANS = ("traction", "decoupled", "codegen")
"""Boolean keyword options of the controllers (the controllers check them again)."""

_NAME = re.compile(r"^[A-Za-z0-9_-]+$")

# Parameter tables per reference type: file key -> (kind, default, unit).
# Kinds: "number", "positive", "vector2", "angle" (deg in the file, rad in code).
_REF_PARAMS: dict[str, dict[str, tuple[str, Any, str]]] = {
    "constant_pose": {
        "point": ("vector2", (0.0, 0.0), "m"),
        "heading_deg": ("angle", 0.0, "deg"),
    },
    "straight_line": {
        "start": ("vector2", (0.0, 0.0), "m"),
        "velocity": ("vector2", (0.1, 0.0), "m/s"),
        "heading_deg": ("angle", 0.0, "deg"),
        "heading_rate_deg": ("angle", 0.0, "deg/s"),
    },
    "circle": {
        "radius": ("positive", 1.0, "m"),
        "speed": ("number", 0.2, "m/s"),
        "center": ("vector2", (0.0, 0.0), "m"),
        "phase_deg": ("angle", 0.0, "deg"),
        "heading_deg": ("angle", 0.0, "deg"),
        "heading_rate_deg": ("angle", 0.0, "deg/s"),
    },
    "lemniscate": {
        "size": ("positive", 1.0, "m"),
        "frequency": ("number", 0.2, "rad/s"),
        "center": ("vector2", (0.0, 0.0), "m"),
        "heading_deg": ("angle", 0.0, "deg"),
        "heading_rate_deg": ("angle", 0.0, "deg/s"),
    },
}

REFERENCE_TYPES: tuple[str, ...] = tuple(_REF_PARAMS)
"""Reference types a study may use (functions of :mod:`qpguide.references`)."""


@dataclass(frozen=True)
class ControllerSpec:
    """One ``[[controller]]`` entry.

    Attributes
    ----------
    name : str
        Registry name (:func:`qpguide.available_controllers`).
    label : str
        Unique label of this entry (tables, legends, run ids).
    options : dict
        Keyword options passed to :func:`qpguide.make_controller`.
    priorities : tuple of str
        Priorities to run; ``("none",)`` for a law that ignores the priority.
    """

    name: str
    label: str
    options: dict[str, Any]
    priorities: tuple[str, ...]


@dataclass(frozen=True)
class RobotSpec:
    """One entry of ``robots``: a model file, its label and the values that replace its own.

    Attributes
    ----------
    name : str
        Label of the robot axis.
    path : Path
        The model file, resolved.
    overrides : dict
        Dotted key -> value (:func:`qpguide.robot.loader.apply_overrides`).
    """

    name: str
    path: Path
    overrides: dict[str, Any] = field(default_factory=dict)

    def load(self) -> Robot:
        """The robot, with the overrides applied."""
        return load_robot(self.path, overrides=self.overrides)

    def assets(self) -> tuple[Path, ...]:
        """Files besides the model file that the robot is read from (a user's MJCF)."""
        contact = self.load().contact
        return () if contact is None or contact.mjcf is None else (Path(contact.mjcf),)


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
    """One ``[[reference]]`` entry; ``params`` in file units (degrees)."""

    name: str
    type: str
    params: dict[str, Any]

    def build(self) -> references.PathHeadingReference:
        """The reference object of :mod:`qpguide.references`."""
        kw: dict[str, Any] = {}
        for key, value in self.params.items():
            kind = _REF_PARAMS[self.type][key][0]
            if kind == "angle":
                kw[key.removesuffix("_deg")] = math.radians(value)
            elif kind == "vector2":
                kw[key] = (float(value[0]), float(value[1]))
            else:
                kw[key] = float(value)
        if self.type == "circle":
            return references.circle(**kw)
        if self.type == "lemniscate":
            return references.lemniscate(**kw)
        if self.type == "straight_line":
            return references.straight_line(**kw)
        return references.constant_pose(**kw)


@dataclass(frozen=True)
class InitialSpec:
    """An initial pose ``(x [m], y [m], phi [rad])``; ``sample`` is set for random ones."""

    name: str
    pose: tuple[float, float, float]
    sample: int | None = None


@dataclass(frozen=True)
class RandomInitial:
    """``[random_initial]``: seeded initial errors about the reference at ``t = 0``.

    Attributes
    ----------
    count : int
    seed : int
    position_error : (lo, hi)
        Range of ``|e_r(0)|`` [m]; the direction is uniform.
    heading_error : (lo, hi)
        Range of ``|e_phi(0)|`` [rad]; the sign is uniform.
    """

    count: int
    seed: int
    position_error: tuple[float, float]
    heading_error: tuple[float, float]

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


@dataclass(frozen=True)
class Study:
    """A validated study file.

    Attributes
    ----------
    name, description : str
    source : Path
        The study file.
    text : str
        The file as read (copied into the results folder).
    robots : tuple of RobotSpec
        Robot model files, resolved, with their labels and overrides.
    duration, dt : float
        Simulated time and guidance period [s].
    priorities : tuple of str
    plants : tuple of PlantSpec
    kr : float or ((a, b), (b, c))
        ``Kr`` [1/s].
    kphi : float
        ``Kphi`` [1/s].
    position_tol : float
        [m].
    heading_tol : float
        [rad].
    order_margin : float
        :func:`qpguide.metrics.decided_order`: a run tests the convergence
        order only when both errors start at least this many tolerances away.
    controllers : tuple of ControllerSpec
    references : tuple of ReferenceSpec
    initials : tuple of InitialSpec
        The named initial poses.
    random_initial : RandomInitial or None
    design : Mapping or None
        The ``[design]`` table as written (:mod:`qpguide.design.schema` checks it).
    series : {"full", "decimated", "none"}
        ``[storage] series``: the time series each run keeps
        (:data:`SERIES_MODES`).
    """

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
        Malformed file, unknown key, missing or mistyped field, unknown
        controller or reference type, robot file not found or invalid; the
        message names the file and the field.
    """
    p = Path(path)
    data, text = read_toml_text(p, StudyError)
    return parse_study(data, p, text)


def parse_study(data: Mapping[str, Any], source: Path, text: str = "") -> Study:
    """Validate an already parsed study table (see :func:`load_study`)."""
    src = str(source)
    top = Fields(data, src, "", StudyError)
    name = _name(top, "name")
    description = top.string("description", "")
    robots = _robots(top, source)
    duration = top.number("duration", **_rng("duration"))
    dt = top.number("dt", 0.01, **_rng("dt"))
    try:
        steps = step_count(duration, dt)
    except ValueError as exc:
        raise top.fail("dt", str(exc)) from None
    if steps > MAX_STEPS:
        raise top.fail("dt", f"duration {duration:g} s at dt = {dt:g} s is {steps} steps, "
                       f"more than {MAX_STEPS}", "fix: a larger dt or a shorter duration")
    priorities = _priorities(top, "priorities", PRIORITIES)
    plants = _plants(top)
    kr, kphi = _gains(top)
    position_tol, heading_tol, order_margin = _tolerances(top)
    controllers = _controllers(top, priorities)
    labels = {c.label for c in controllers}
    for i, plant in enumerate(plants):
        for j, label in enumerate(plant.controllers or ()):
            if label not in labels:
                raise top.fail(f"plants[{i}].controllers[{j}]", f"no controller labelled "
                               f"{label!r}", f"use labels of [[controller]]: "
                               f"{', '.join(sorted(labels))}")
    refs = _references(top)
    initials = tuple(_initial(f) for f in top.table_list("initial", []))
    _unique(top, "initial", [i.name for i in initials])
    random_initial = _random_initial(top.sub("random_initial")) if top.has("random_initial") \
        else None
    if not initials and random_initial is None:
        raise top.fail("initial", "is missing",
                       "add [[initial]] tables with a pose, or a [random_initial] table")
    if random_initial is not None and any(i.name.startswith("random") for i in initials):
        raise top.fail("initial", "names starting with 'random' are reserved for "
                       "[random_initial] samples", "rename the initial condition")
    # [design]: kept as written here, parsed and checked by qpguide.design.schema
    design = top.raw("design", None)
    if design is not None and not isinstance(design, Mapping):
        raise top.fail("design", f"must be a table, got {design!r}", "use a [design] table")
    series = _storage(top)
    top.finish()
    return Study(name=name, description=description, source=source, text=text, robots=robots,
                 duration=duration, dt=dt, priorities=priorities, plants=plants, kr=kr,
                 kphi=kphi, position_tol=position_tol, heading_tol=heading_tol,
                 controllers=controllers, references=refs, initials=initials,
                 random_initial=random_initial, order_margin=order_margin,
                 design=design, series=series)


SERIES_MODES = ("full", "decimated", "none")
"""Values of ``[storage] series``: every time series, a decimated copy, or none."""


def _storage(top: Fields) -> str:
    if not top.has("storage"):
        return "full"
    f = top.sub("storage")
    series = f.string("series", "full", choices=SERIES_MODES)
    f.finish()
    return series


def _rng(name: str) -> dict[str, Any]:
    """Keyword arguments of :meth:`Fields.number` for the range ``name`` of :data:`RANGES`."""
    lo, hi, unit, fix = RANGES[name]
    return {"within": (lo, hi), "unit": unit, "fix": fix}


def _name(f: Fields, key: str, default: Any = ...) -> str:
    v = f.string(key) if default is ... else f.string(key, default)
    if not _NAME.match(v):
        raise f.fail(key, f"{v!r} is not a valid name",
                     "use letters, digits, '_' and '-' only (it becomes part of file names)")
    return v


def _unique(f: Fields, key: str, names: list[str]) -> None:
    seen: set[str] = set()
    for i, n in enumerate(names):
        if n in seen:
            raise f.fail(f"{key}[{i}]", f"duplicate name {n!r}", "give every entry its own name")
        seen.add(n)


def _robots(top: Fields, source: Path) -> tuple[RobotSpec, ...]:
    raw = top.raw("robots")
    if isinstance(raw, str | Mapping):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise top.fail("robots", f"must be a non-empty array of model files or tables, got "
                       f"{raw!r}", 'use e.g. robots = ["../models/volksbot.toml"]')
    out = []
    for i, item in enumerate(raw):
        key = f"robots[{i}]"
        if isinstance(item, str):
            rel, name, overrides = item, None, {}
        else:
            f = Fields(item, top.source, key, StudyError)
            rel = f.string("file")
            name = _name(f, "name") if f.has("name") else None
            table = f.raw("set", {})
            if not isinstance(table, Mapping):
                raise f.fail("set", f"must be a table of dotted keys, got {table!r}",
                             'use e.g. set = { "dynamics.mu" = 0.3 }')
            overrides = dict(table)
            f.finish()
        p = (source.parent / rel).resolve()
        if not p.is_file():
            raise top.fail(key, f"file {rel!r} not found (looked for {p})",
                           "paths are relative to the study file")
        spec = RobotSpec(name or p.stem, p, overrides)
        try:
            spec.load()
        except ModelError as exc:
            raise top.fail(key, f"invalid robot model: {exc}") from None
        out.append(spec)
    if len({r.name for r in out}) != len(out):
        raise top.fail("robots", "two entries have the same label",
                       "the file stem (or 'name') labels the robot axis; give each its own")
    return tuple(out)


def _priorities(f: Fields, key: str, default: Any) -> tuple[str, ...]:
    vals = f.string_list(key, list(default))
    if not vals:
        raise f.fail(key, "is empty", "use 'position', 'heading' or both")
    for v in vals:
        if v not in PRIORITIES:
            raise f.fail(key, f"unknown priority {v!r}", "use 'position' or 'heading'")
    return tuple(dict.fromkeys(vals))


def _plants(top: Fields) -> tuple[PlantSpec, ...]:
    raw = top.raw("plants", ["kinematic"])
    if isinstance(raw, str | Mapping):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise top.fail("plants", f"must be a non-empty array of plant names or tables, got "
                       f"{raw!r}",
                       f"use e.g. plants = [\"kinematic\"]; plants: {', '.join(PLANTS)}")
    out = []
    for i, item in enumerate(raw):
        key = f"plants[{i}]"
        if isinstance(item, str):
            if item not in PLANTS:
                raise top.fail(key, f"unknown plant {item!r}", f"use one of {', '.join(PLANTS)}")
            out.append(PlantSpec(item, item))
            continue
        f = Fields(item, top.source, key, StudyError)
        plant = f.string("plant", choices=tuple(PLANTS))
        lowlevel = f.string("lowlevel") if f.has("lowlevel") else None
        default = plant if lowlevel is None else f"{plant}_{lowlevel}"
        name = _name(f, "name", default)
        controllers = tuple(f.string_list("controllers")) if f.has("controllers") else None
        options = {k: v for k, v in item.items()
                   if k not in ("name", "plant", "lowlevel", "controllers")}
        _plant_options(f, options)
        out.append(PlantSpec(name, plant, lowlevel, options, controllers))
    _unique(top, "plants", [p.name for p in out])
    return tuple(out)


def _plant_options(f: Fields, options: Mapping[str, Any]) -> None:
    """Check the plant options this module knows (:data:`PLANT_OPTION_RANGES`)."""
    for key, value in options.items():
        name = f"{f.source}: field '{f.path(key)}'"
        if key in PLANT_OPTION_RANGES:
            kind, lo, hi, unit = PLANT_OPTION_RANGES[key]
            if kind == "bool":
                validate.boolean(name, value, error=StudyError)
            elif kind == "int":
                validate.integer(name, value, minimum=int(lo), maximum=int(hi),
                                 error=StudyError)
            else:
                validate.within(name, value, lo, hi, unit=unit, error=StudyError,
                                fix=f"give {key} in {unit}")
        elif key == "lowlevel_options" and isinstance(value, Mapping):
            for k in LOWLEVEL_BOOLEANS:
                if k in value:
                    validate.boolean(f"{f.source}: field '{f.path(key)}.{k}'", value[k],
                                     error=StudyError)


def _gains(top: Fields) -> tuple[float | tuple[tuple[float, float], tuple[float, float]], float]:
    if not top.has("gains"):
        return 2.0, 2.0
    g = top.sub("gains")
    raw = g.raw("kr", 2.0)
    try:
        k11, k12, k22 = position_gain(raw)
    except (ValueError, TypeError) as exc:
        raise g.fail("kr", f"{exc}", "use a positive number or [[a, b], [b, c]] with "
                     "a > 0 and a c > b^2") from None
    kr: float | tuple[tuple[float, float], tuple[float, float]]
    if isinstance(raw, int | float):
        kr = g.check_number("kr", raw, **_rng("kr"))
    else:
        for name, v in (("kr[0][0]", k11), ("kr[0][1]", k12), ("kr[1][1]", k22)):
            g.check_number(name, v, **_rng("kr_entry"))
        kr = ((k11, k12), (k12, k22))
    kphi = g.number("kphi", 2.0, **_rng("kphi"))
    g.finish()
    return kr, kphi


def _tolerances(top: Fields) -> tuple[float, float, float]:
    if not top.has("tolerances"):
        return POSITION_TOL, HEADING_TOL, ORDER_MARGIN
    t = top.sub("tolerances")
    pos = t.number("position", POSITION_TOL, **_rng("position_tol"))
    head = t.number("heading", HEADING_TOL, **_rng("heading_tol"))
    margin = t.number("order_margin", ORDER_MARGIN, positive=True)
    if margin < 1.0:
        raise t.fail("order_margin", f"is {margin:g}, below 1",
                     "use 1 (only errors that start within their tolerance make a run "
                     "trivial) or more")
    margin = t.check_number("order_margin", margin, **_rng("order_margin"))
    t.finish()
    return pos, head, margin


def _controllers(top: Fields, priorities: tuple[str, ...]) -> tuple[ControllerSpec, ...]:
    out = []
    known = available_controllers()
    for f in top.table_list("controller"):
        name = f.string("name")
        if name not in known:
            raise f.fail("name", f"unknown controller {name!r}",
                         f"available: {', '.join(known)}")
        label = _name(f, "label", name)
        opts = f.raw("options", {})
        if not isinstance(opts, Mapping):
            raise f.fail("options", f"must be a table, got {opts!r}", "use options = { ... }")
        for k in CONTROLLER_BOOLEANS:
            if k in opts:
                validate.boolean(f"{f.source}: field '{f.path('options')}.{k}'", opts[k],
                                 error=StudyError)
        own = _priorities(f, "priorities", priorities)
        f.finish()
        prios = own if controller_class(name).uses_priority else ("none",)
        out.append(ControllerSpec(name, label, dict(opts), prios))
    if not out:
        raise top.fail("controller", "is empty", "add at least one [[controller]] table")
    _unique(top, "controller", [c.label for c in out])
    return tuple(out)


def _references(top: Fields) -> tuple[ReferenceSpec, ...]:
    out = []
    for f in top.table_list("reference"):
        name = _name(f, "name")
        rtype = f.string("type", choices=REFERENCE_TYPES)
        params: dict[str, Any] = {}
        for key, (kind, default, unit) in _REF_PARAMS[rtype].items():
            lo, hi, _, fix = RANGES[_REF_RANGE[key]]
            if kind == "vector2":
                params[key] = f.vector(key, 2, default, unit=unit, within=(lo, hi), fix=fix)
            else:
                params[key] = f.number(key, default, unit=unit, within=(lo, hi), fix=fix)
        f.finish()
        spec = ReferenceSpec(name, rtype, params)
        try:
            spec.build()
        except ValueError as exc:
            raise f.fail("type", f"invalid reference: {exc}") from None
        out.append(spec)
    if not out:
        raise top.fail("reference", "is empty", "add at least one [[reference]] table")
    _unique(top, "reference", [r.name for r in out])
    return tuple(out)


def _initial(f: Fields) -> InitialSpec:
    name = _name(f, "name")
    x, y, phi_deg = f.vector("pose", 3, unit="m, m, deg")
    for i, v in enumerate((x, y)):
        f.check_number(f"pose[{i}]", v, **_rng("point"))
    f.check_number("pose[2]", phi_deg, **_rng("pose_phi"))
    f.finish()
    return InitialSpec(name, (x, y, math.radians(phi_deg)))


def _range(f: Fields, key: str, unit: str, upper: float = math.inf) -> tuple[float, float]:
    lo, hi = f.vector(key, 2, unit=unit)
    if not 0.0 <= lo <= hi <= upper:
        bound = f" <= {upper:g}" if math.isfinite(upper) else ""
        raise f.fail(key, f"must be [lo, hi] with 0 <= lo <= hi{bound} [{unit}], got "
                     f"[{lo}, {hi}]")
    return lo, hi


def _random_initial(f: Fields) -> RandomInitial:
    count = f.integer("count", minimum=1, maximum=10_000,
                      fix="at most 10000 random initial conditions per study")
    seed = f.integer("seed", minimum=0, maximum=2**63 - 1)
    pos = _range(f, "position_error", "m", RANGES["position_error"][1])
    head = _range(f, "heading_error_deg", "deg", 180.0)
    f.finish()
    return RandomInitial(count, seed, pos, (math.radians(head[0]), math.radians(head[1])))
