"""A study is the product of its axes: :func:`expand` lists its runs with stable ids.

A run id, ``<robot>.<reference>.<initial>.<plant>.<label>.<priority>``, names its place
on every axis, independent of the order of the entries and of the execution.
:meth:`RunSpec.fingerprint` hashes everything that determines the result: a finished run
is reused on resume only if its fingerprint matches.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.robot.model import Robot
from qpguide.sim.plants.motor_driven import DEFAULT_LOWLEVEL
from qpguide.studies.schema import (
    ControllerSpec,
    InitialSpec,
    PlantSpec,
    ReferenceSpec,
    RobotSpec,
    Study,
)

__all__ = ["RunSpec", "expand", "AXES", "robot_model", "model_assets", "with_fingerprints",
           "count_runs", "check_size", "MAX_RUNS", "MAX_SAMPLES"]

MAX_RUNS = 200_000
"""Most runs a study may have (``montecarlo_large`` has 10^4)."""

MAX_SAMPLES = 1_000_000_000
"""Most guidance steps a study may take over all its runs (runs x duration / dt)."""

AXES = ("robot", "reference", "initial", "plant", "label", "priority")
"""The axes of a study, in run-id order."""


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs; picklable, so it can go to another process or machine.

    ``robot`` is the robot's label, ``robot_path`` its model file (absolute),
    ``robot_assets`` the other files it is read from (a user's MJCF; their bytes are
    part of the fingerprint); ``priority`` is ``"none"`` for a law that ignores it.
    Units: ``duration``, ``dt`` [s]; ``kr``, ``kphi`` [1/s]; ``position_tol`` [m],
    ``heading_tol`` [rad].
    """

    run_id: str
    robot: str
    robot_path: str
    robot_overrides: dict[str, Any]
    controller: ControllerSpec
    priority: str
    plant: PlantSpec
    reference: ReferenceSpec
    initial: InitialSpec
    duration: float
    dt: float
    kr: float | tuple[tuple[float, float], tuple[float, float]]
    kphi: float
    position_tol: float
    heading_tol: float
    robot_assets: tuple[str, ...] = ()
    series: str = "full"

    @property
    def axes(self) -> dict[str, Any]:
        """The run's coordinates on the study axes, plus what the tables group by."""
        return {
            "robot": self.robot,
            "reference": self.reference.name,
            "initial": self.initial.name,
            "initial_kind": "named" if self.initial.sample is None else "random",
            "plant": self.plant.name,
            "plant_type": self.plant.plant,
            "lowlevel": ("" if self.plant.plant == "kinematic"
                         else self.plant.lowlevel or DEFAULT_LOWLEVEL),
            "feedback": str(self.plant.options.get("feedback", "truth")),
            "label": self.controller.label,
            "controller": self.controller.name,
            "priority": self.priority,
        }

    def description(self) -> dict[str, Any]:
        """JSON-able description of the run (stored beside its results)."""
        return {
            "run_id": self.run_id,
            **self.axes,
            "robot_path": self.robot_path,
            "robot_overrides": self.robot_overrides,
            "controller_options": self.controller.options,
            "plant_spec": {"plant": self.plant.plant, "lowlevel": self.plant.lowlevel,
                           "options": self.plant.options},
            "reference_spec": {"type": self.reference.type, **self.reference.params},
            "pose0": list(self.initial.pose),
            "duration": self.duration,
            "dt": self.dt,
            "kr": self.kr,
            "kphi": self.kphi,
            "position_tol": self.position_tol,
            "heading_tol": self.heading_tol,
            "series": self.series,
        }

    def fingerprint(self) -> str:
        """SHA-256 (16 hex digits) of :meth:`description`, the robot's files and the
        version (as :func:`with_fingerprints` fixed it, if it did). A code change within
        one version does not change it: rerun with ``--fresh`` after changing a law."""
        fixed = self.__dict__.get("_fingerprint")
        if isinstance(fixed, str):
            return fixed
        return _fingerprint(self, _read_model)


def _read_model(path: str) -> bytes:
    return Path(path).read_bytes()


def _fingerprint(spec: RunSpec, read: Callable[[str], bytes]) -> str:
    from qpguide.version import __version__

    h = hashlib.sha256(json.dumps(spec.description(), sort_keys=True, default=list).encode())
    h.update(read(spec.robot_path))
    for asset in spec.robot_assets:
        h.update(read(asset))
    h.update(__version__.encode())
    return h.hexdigest()[:16]


def with_fingerprints(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """Copies of ``specs`` carrying their fingerprint (each robot file read once)."""
    files: dict[str, bytes] = {}

    def read(path: str) -> bytes:
        if path not in files:
            files[path] = _read_model(path)
        return files[path]

    out = []
    for spec in specs:
        copy = dataclasses.replace(spec)
        object.__setattr__(copy, "_fingerprint", _fingerprint(copy, read))
        out.append(copy)
    return out


@lru_cache(maxsize=32)
def _parse(path: str, overrides_json: str, digest: str) -> Robot:
    return RobotSpec(Path(path).stem, Path(path), json.loads(overrides_json)).load()


def robot_model(path: str | Path, overrides: Mapping[str, Any]) -> Robot:
    """The robot of a model file with ``overrides``, parsed once per content in a process;
    a :class:`~qpguide.errors.ModelError` if it is invalid."""
    p = Path(path).resolve()
    digest = hashlib.sha256(_read_model(str(p))).hexdigest()
    return _parse(str(p), json.dumps(dict(overrides), sort_keys=True, default=list), digest)


def model_assets(robot: Robot) -> tuple[Path, ...]:
    """Files besides the model file that ``robot`` is read from (a user's MJCF)."""
    contact = robot.contact
    return () if contact is None or contact.mjcf is None else (Path(contact.mjcf),)


def _runs_for(study: Study, robot: RobotSpec, assets: tuple[str, ...], ref: ReferenceSpec,
              init: InitialSpec, plant: PlantSpec, ctrl: ControllerSpec) -> list[RunSpec]:
    if plant.controllers is not None and ctrl.label not in plant.controllers:
        return []
    return [
        RunSpec(
            run_id=".".join((robot.name, ref.name, init.name, plant.name, ctrl.label, prio)),
            robot=robot.name, robot_path=str(robot.path), robot_overrides=dict(robot.overrides),
            controller=ctrl, priority=prio, plant=plant,
            reference=ref, initial=init, duration=study.duration, dt=study.dt, kr=study.kr,
            kphi=study.kphi, position_tol=study.position_tol, heading_tol=study.heading_tol,
            robot_assets=assets, series=study.series,
        )
        for prio in ctrl.priorities
    ]


def count_runs(study: Study) -> int:
    """``len(expand(study))``, counted without listing the runs."""
    inits = len(study.initials) + (0 if study.random_initial is None
                                   else study.random_initial.count)
    per_plant = 0
    for plant in study.plants:
        per_plant += sum(len(c.priorities) for c in study.controllers
                         if plant.controllers is None or c.label in plant.controllers)
    return len(study.robots) * len(study.references) * inits * per_plant


def check_size(study: Study, runs: int | None = None) -> None:
    """Refuse (:class:`StudyError`) a study of more than :data:`MAX_RUNS` runs (default
    :func:`count_runs`) or :data:`MAX_SAMPLES` steps, naming the estimate and the fix."""
    n = count_runs(study) if runs is None else runs
    steps = max(1, round(study.duration / study.dt))
    samples = n * steps
    axes = (f"{len(study.robots)} robots x {len(study.references)} references x "
            f"{len(study.initials) + (study.random_initial.count if study.random_initial else 0)}"
            f" initial conditions x the plants, controllers and priorities")
    if n > MAX_RUNS:
        raise StudyError(f"{study.source}: the study has {n} runs ({axes}), more than the "
                         f"{MAX_RUNS} a study may have (about {n * 2 // 1000} MB of records "
                         f"alone, and {samples:.3g} guidance steps); fix: fewer entries on "
                         "its axes, a smaller [random_initial] count, or several studies")
    if samples > MAX_SAMPLES:
        raise StudyError(f"{study.source}: the study takes {samples:.3g} samples, guidance "
                         f"steps ({n} runs x {steps} steps of duration / dt), more than "
                         f"{MAX_SAMPLES:.0e}; fix: a shorter duration, a larger dt, or fewer runs")


def expand(study: Study) -> list[RunSpec]:
    """All runs of ``study``, in axis order, named initial conditions before random ones;
    a :class:`StudyError` if it is too large (:func:`check_size`)."""
    check_size(study)
    runs: list[RunSpec] = []
    for robot in study.robots:
        assets = tuple(str(p) for p in model_assets(robot_model(robot.path, robot.overrides)))
        for ref in (r.for_robot(robot) for r in study.references):
            inits = list(study.initials)
            if study.random_initial is not None:
                inits += study.random_initial.poses(ref)
            for init in inits:
                for plant in study.plants:
                    for ctrl in study.controllers:
                        runs += _runs_for(study, robot, assets, ref, init, plant, ctrl)
    return runs
