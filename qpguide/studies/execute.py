"""One run, anywhere: build robot, controller and reference, simulate, measure.

:func:`execute` is a top-level function of a picklable :class:`RunSpec`, so
the same code runs in the calling process, in a process pool or on a Dask
worker. Workers compute and return; only the calling process writes files
(:mod:`qpguide.studies.storage`), so no two writers ever meet.

Controllers and plants are found by name (:func:`qpguide.make_controller`,
:func:`qpguide.simulate`): laws and plants added to the registry need no
change here.
"""

from __future__ import annotations

import io
import json
import math
import time
import traceback
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.registry import make_controller
from qpguide.metrics import RunMetrics, compute_metrics
from qpguide.results.table import METRIC_FIELDS, STRING_COLUMNS
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot
from qpguide.sim.simulate import simulate
from qpguide.studies.expand import RunSpec

__all__ = ["RunOutcome", "execute", "build_controller", "run_robot"]


@dataclass
class RunOutcome:
    """What a worker returns.

    Attributes
    ----------
    run_id : str
    record : dict
        JSON-able: the run description, fingerprint, ``status`` (``"ok"`` or
        ``"error"``), ``error`` text and traceback, warnings, metrics and the
        wall time of the run [s].
    npz : bytes or None
        The :class:`~qpguide.sim.result.SimResult` as ``.npz`` bytes in the
        compact format (``to_npz(compact=True)``; ``None`` if the run raised).
    """

    run_id: str
    record: dict[str, Any]
    npz: bytes | None = field(default=None, repr=False)


@lru_cache(maxsize=32)
def _load(path: str, overrides_json: str) -> Robot:
    return load_robot(path, overrides=json.loads(overrides_json))


def run_robot(spec: RunSpec) -> Robot:
    """The run's robot: its model file with the study's overrides (cached per process)."""
    return _load(spec.robot_path, json.dumps(spec.robot_overrides, sort_keys=True))


def build_controller(spec: RunSpec, robot: Robot) -> GuidanceLaw:
    """The run's controller, from the registry."""
    prio = spec.priority if spec.priority != "none" else "position"
    kr = np.array(spec.kr) if isinstance(spec.kr, tuple) else spec.kr
    return make_controller(spec.controller.name, robot, priority=prio, kr=kr, kphi=spec.kphi,
                           **spec.controller.options)


def execute(spec: RunSpec) -> RunOutcome:
    """Run ``spec``; an exception is caught and recorded, never raised."""
    record: dict[str, Any] = {**spec.description(), "fingerprint": spec.fingerprint()}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            robot = run_robot(spec)
            controller = build_controller(spec, robot)
            result = simulate(robot, controller, spec.reference.build(), spec.initial.pose,
                              spec.duration, spec.dt, plant=spec.plant.plant,
                              lowlevel=spec.plant.lowlevel, **spec.plant.options)
            result.meta.update(run_id=spec.run_id, fingerprint=record["fingerprint"],
                               label=spec.controller.label,
                               reference=spec.reference.name, initial=spec.initial.name,
                               plant_label=spec.plant.name)
            metrics = compute_metrics(result, spec.position_tol, spec.heading_tol)
            buf = io.BytesIO()
            result.to_npz(buf, compact=True)
            npz: bytes | None = buf.getvalue()
            record.update(status="ok", error="", traceback="",
                          metrics=_jsonable_metrics(metrics))
            if _explains_gap(spec):
                record["gap"] = _gap_record(spec, robot, result)
        except Exception as exc:  # noqa: BLE001 - a failing run is recorded, the study goes on
            npz = None
            record.update(status="error", error=f"{type(exc).__name__}: {exc}",
                          traceback=traceback.format_exc(),
                          metrics={k: "" if k in STRING_COLUMNS else math.nan
                                   for k in METRIC_FIELDS})
    record["wall_time"] = time.perf_counter() - t0
    record["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    return RunOutcome(spec.run_id, record, npz)


def _explains_gap(spec: RunSpec) -> bool:
    """The paper's law on the kinematic plant from a named initial condition."""
    return (spec.controller.name == "sigma" and not spec.controller.options
            and spec.plant.plant == "kinematic" and spec.priority != "none"
            and not spec.initial.name.startswith("random"))


def _gap_record(spec: RunSpec, robot: Robot, result: Any) -> dict[str, Any]:
    """Where the paper's law leaves the most of the bound unused, wheel by wheel.

    Replays the run's states through ``sigma`` and ``exact``
    (:func:`qpguide.analysis.gap.largest_gap`); the text goes into the run's
    record, so the report can show it without importing a controller.
    """
    from qpguide.analysis.gap import largest_gap

    kr = np.array(spec.kr) if isinstance(spec.kr, tuple) else spec.kr
    try:
        g = largest_gap(robot, result, spec.reference.build(), spec.priority, kr, spec.kphi)
    except Exception as exc:  # noqa: BLE001 - an explanation must not fail the run
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"t": g.t, "priority": g.priority, "sigma_bound_use": g.sigma_bound_use,
            "exact_bound_use": g.exact_bound_use, "text": g.describe()}


def _jsonable_metrics(m: RunMetrics) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in m.as_dict().items():
        out[k] = v if isinstance(v, str) else (int(v) if isinstance(v, int) else float(v))
    return out
