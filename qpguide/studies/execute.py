"""One run, anywhere: build robot, controller and reference, simulate, measure.

:func:`execute` is a top-level function of a picklable :class:`RunSpec`, so the same
code runs here, in a process pool or on a Dask worker; workers compute and return, only
the calling process writes files. Controllers and plants are found by name.
"""

from __future__ import annotations

import io
import json
import math
import time
import traceback
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.registry import PAPER_LAW, batch_options, make_controller
from qpguide.metrics import RunMetrics, batch_series, compute_metrics, series_metrics
from qpguide.results.table import METRIC_FIELDS, STRING_COLUMNS
from qpguide.robot.model import Robot
from qpguide.sim.batch import BatchResult, simulate_batch
from qpguide.sim.plants import IDEAL_PLANT
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import simulate
from qpguide.studies.expand import RunSpec, robot_model

__all__ = ["RunOutcome", "execute", "execute_work", "plan_work", "batch_key",
           "series_bytes", "build_controller", "run_robot", "MIN_BATCH", "MAX_BATCH"]


@dataclass
class RunOutcome:
    """What a worker returns: the JSON-able ``record`` (description, fingerprint,
    ``status`` ``"ok"`` or ``"error"``, error and traceback, warnings, metrics, wall time
    [s]) and the compact ``.npz`` bytes of the series (``None`` if none is kept)."""

    run_id: str
    record: dict[str, Any]
    npz: bytes | None = field(default=None, repr=False)


def run_robot(spec: RunSpec) -> Robot:
    """The run's robot (:func:`~qpguide.studies.expand.robot_model`)."""
    return robot_model(spec.robot_path, spec.robot_overrides)


def build_controller(spec: RunSpec, robot: Robot) -> GuidanceLaw:
    """The run's controller, from the registry."""
    prio = spec.priority if spec.priority != "none" else "position"
    return make_controller(spec.controller.name, robot, priority=prio, kr=_kr(spec),
                           kphi=spec.kphi, **spec.controller.options)


def _kr(spec: RunSpec) -> Any:
    return np.array(spec.kr) if isinstance(spec.kr, tuple) else spec.kr


def _name(result: SimResult, spec: RunSpec, fingerprint: str) -> None:
    """Write what identifies the run into the result's ``meta``."""
    result.meta.update(run_id=spec.run_id, fingerprint=fingerprint, label=spec.controller.label,
                       reference=spec.reference.name, initial=spec.initial.name,
                       plant_label=spec.plant.name)


def _texts(caught: list[warnings.WarningMessage]) -> list[str]:
    return sorted({f"{w.category.__name__}: {w.message}" for w in caught})


def execute(spec: RunSpec) -> RunOutcome:
    """Run ``spec``; an exception is caught and recorded, never raised."""
    record: dict[str, Any] = {**spec.description(), "fingerprint": spec.fingerprint()}
    t0 = time.perf_counter()
    npz: bytes | None = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            robot = run_robot(spec)
            controller = build_controller(spec, robot)
            result = simulate(robot, controller, spec.reference.build(robot), spec.initial.pose,
                              spec.duration, spec.dt, plant=spec.plant.plant,
                              lowlevel=spec.plant.lowlevel, **spec.plant.options)
            _name(result, spec, record["fingerprint"])
            metrics = compute_metrics(result, spec.position_tol, spec.heading_tol)
            npz = series_bytes(result, spec.series)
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
    record["warnings"] = _texts(caught)
    return RunOutcome(spec.run_id, record, npz)


def series_bytes(result: SimResult, series: str) -> bytes | None:
    """The compact ``.npz`` of ``result`` (``series="full"``), of its decimated copy, or
    ``None``."""
    if series == "none":
        return None
    if series == "decimated":
        result = result.decimated()
    buf = io.BytesIO()
    result.to_npz(buf, compact=True)
    return buf.getvalue()


# -- batches ------------------------------------------------------------------------------

MIN_BATCH = 12
"""Fewest runs worth a batch: below, :func:`~qpguide.sim.batch.simulate_batch` costs
more than the runs one by one (``qpguide bench batch``)."""

MAX_BATCH = 1000
"""Most runs in one batch: 1000 runs of 30 s at 100 Hz on three wheels hold about 530 MB
of series (120 MB keeping metrics only), and an interrupted batch is lost whole."""


def batch_key(spec: RunSpec) -> tuple[Any, ...] | None:
    """What runs must share to be executed as one batch, or ``None`` if ``spec`` cannot be:
    a law with a batched form and only per-run options
    (:func:`~qpguide.guidance.registry.batch_options`), on the kinematic plant without
    options. A batch's runs differ only in start pose, ``Kr``, ``Kphi``, ``c1`` and label.
    """
    ctrl = spec.controller
    per_run = batch_options(ctrl.name)
    if (per_run is None or set(ctrl.options) - set(per_run)
            or spec.plant.plant != IDEAL_PLANT or spec.plant.options or spec.plant.lowlevel):
        return None
    return (spec.robot, spec.robot_path, json.dumps(spec.robot_overrides, sort_keys=True),
            spec.robot_assets, ctrl.name, spec.priority, spec.plant.name,
            spec.reference.name, spec.reference.type,
            json.dumps(spec.reference.params, sort_keys=True, default=list), spec.duration,
            spec.dt, spec.position_tol, spec.heading_tol, spec.series)


def execute_work(specs: Sequence[RunSpec]) -> list[RunOutcome]:
    """Run one item of :func:`plan_work`: one run (:func:`execute`), or several of one
    :func:`batch_key` as one batch; never raises.

    Each outcome of a batch is :func:`execute`'s, bit for bit, with ``"batch_size"`` and an
    equal share of the wall time; if the batch raises, every run is executed alone.
    """
    if len(specs) == 1:
        return [execute(specs[0])]
    t0 = time.perf_counter()
    first = specs[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            robot = run_robot(first)
            laws = [build_controller(s, robot) for s in specs]
            kr = [np.array(law.position_task.matrix) for law in laws]
            kphi = [law.heading_task.kphi for law in laws]
            c1 = [cast(Any, law).c1 for law in laws] if hasattr(laws[0], "c1") else None
            reference = first.reference.build(robot)
            gap = [_explains_gap(s) for s in specs]
            full = first.series != "none" or any(gap)
            batch = simulate_batch(robot, laws[0], reference,
                                   np.array([s.initial.pose for s in specs]), first.duration,
                                   first.dt, kr=np.array(kr), kphi=kphi, c1=c1,
                                   record="full" if full else "metrics")
            metrics = series_metrics(batch_series(batch), first.position_tol,
                                     first.heading_tol)
        except Exception:  # noqa: BLE001 - every run again alone, each failure with its run
            return [execute(s) for s in specs]
    texts = _texts(caught)
    outcomes: list[RunOutcome] = []
    alone: list[RunOutcome] = []
    for i, spec in enumerate(specs):
        try:
            outcomes.append(_batched_outcome(spec, i, batch, metrics[i], full, gap[i], robot,
                                             texts))
        except Exception:  # noqa: BLE001 - this run again alone, its failure recorded with it
            alone.append(execute(spec))
    wall = (time.perf_counter() - t0) / len(specs)
    for o in outcomes:
        o.record["wall_time"] = wall
    return outcomes + alone


def _batched_outcome(spec: RunSpec, i: int, batch: BatchResult, metrics: RunMetrics, full: bool,
                     gap: bool, robot: Robot, warning_texts: list[str]) -> RunOutcome:
    """Run ``i`` of a batch as :func:`execute` records it, with all the batch's warnings."""
    record: dict[str, Any] = {**spec.description(), "fingerprint": spec.fingerprint(),
                              "status": "ok", "error": "", "traceback": "",
                              "metrics": _jsonable_metrics(metrics), "batch_size": len(batch)}
    npz = None
    if full:
        result = batch.result(i)
        _name(result, spec, record["fingerprint"])
        npz = series_bytes(result, spec.series)
        if gap:
            record["gap"] = _gap_record(spec, robot, result)
    record["warnings"] = warning_texts
    return RunOutcome(spec.run_id, record, npz)


def plan_work(specs: Sequence[RunSpec], workers: int) -> list[tuple[RunSpec, ...]]:
    """The items of work of ``specs``: batches of runs that share a :func:`batch_key`,
    first, then single runs. A group is split into about equal batches of
    :data:`MIN_BATCH` to :data:`MAX_BATCH` runs, one per worker at least.
    """
    groups: dict[tuple[Any, ...], list[RunSpec]] = {}
    singles: list[tuple[RunSpec, ...]] = []
    for spec in specs:
        key = batch_key(spec)
        # a run whose record explains the sigma-exact gap needs its whole series; alone,
        # it does not make a metrics-only batch keep every series
        if key is None or _explains_gap(spec):
            singles.append((spec,))
        else:
            groups.setdefault(key, []).append(spec)
    batches: list[tuple[RunSpec, ...]] = []
    for group in groups.values():
        n = len(group)
        if n < MIN_BATCH:
            singles.extend((s,) for s in group)
            continue
        parts = max(-(-n // MAX_BATCH), min(max(workers, 1), n // MIN_BATCH))
        base, extra = divmod(n, parts)  # sizes differ by one at most, none below MIN_BATCH
        start = 0
        for i in range(parts):
            size = base + (i < extra)
            batches.append(tuple(group[start:start + size]))
            start += size
    return batches + singles


def _explains_gap(spec: RunSpec) -> bool:
    """The paper's law on the kinematic plant from a named initial condition."""
    return (spec.controller.name == PAPER_LAW and not spec.controller.options
            and spec.plant.plant == IDEAL_PLANT and spec.priority != "none"
            and not spec.initial.name.startswith("random"))


def _gap_record(spec: RunSpec, robot: Robot, result: Any) -> dict[str, Any]:
    """Where the paper's law leaves the most of the bound unused
    (:func:`qpguide.analysis.gap.largest_gap`), for the run's record."""
    from qpguide.analysis.gap import largest_gap

    try:
        g = largest_gap(robot, result, spec.reference.build(robot), spec.priority, _kr(spec),
                        spec.kphi)
    except Exception as exc:  # noqa: BLE001 - an explanation must not fail the run
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"t": g.t, "priority": g.priority, "sigma_bound_use": g.sigma_bound_use,
            "exact_bound_use": g.exact_bound_use, "text": g.describe()}


def _jsonable_metrics(m: RunMetrics) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in m.as_dict().items():
        out[k] = v if isinstance(v, str) else (int(v) if isinstance(v, int) else float(v))
    return out
