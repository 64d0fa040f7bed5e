"""One run, anywhere: build robot, controller and reference, simulate, measure.

:func:`execute` is a top-level function of a picklable :class:`RunSpec`, so
the same code runs in the calling process, in a process pool or on a Dask
worker. Workers compute and return; only the calling process writes files
(:mod:`qpguide.studies.storage`), so no two writers ever meet.

Controllers and plants are found by name, so registered ones need no change here.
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

__all__ = ["RunOutcome", "execute", "execute_batch", "execute_work", "plan_work", "batch_key",
           "series_bytes", "build_controller", "run_robot", "MIN_BATCH", "MAX_BATCH"]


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


def run_robot(spec: RunSpec) -> Robot:
    """The run's robot: its model file with the study's overrides (parsed once per process,
    :func:`~qpguide.studies.expand.robot_model`)."""
    return robot_model(spec.robot_path, spec.robot_overrides)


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
    npz: bytes | None = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            robot = run_robot(spec)
            controller = build_controller(spec, robot)
            result = simulate(robot, controller, spec.reference.build(robot), spec.initial.pose,
                              spec.duration, spec.dt, plant=spec.plant.plant,
                              lowlevel=spec.plant.lowlevel, **spec.plant.options)
            result.meta.update(run_id=spec.run_id, fingerprint=record["fingerprint"],
                               label=spec.controller.label,
                               reference=spec.reference.name, initial=spec.initial.name,
                               plant_label=spec.plant.name)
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
    record["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    return RunOutcome(spec.run_id, record, npz)


def series_bytes(result: SimResult, series: str) -> bytes | None:
    """What a run keeps of its time series: the compact ``.npz`` of ``result``, of its
    decimated copy (:meth:`~qpguide.sim.result.SimResult.decimated`), or nothing."""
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
more than the runs one by one (``qpguide bench batch``), as each worker loads the
compiled loop of a law from numba's cache once (or compiles it on a fresh install)."""

MAX_BATCH = 1000
"""Most runs in one batch. 1000 runs of 30 s at 100 Hz on three wheels hold about 120 MB
of series while they keep metrics only and about 530 MB while they keep every series
(also for a decimated study, which decimates afterwards); and a whole batch is lost when
a study is interrupted during it."""


def batch_key(spec: RunSpec) -> tuple[Any, ...] | None:
    """What runs must share to be executed as one batch, or ``None`` if ``spec`` cannot be.

    A law with a batched form and only the options a batch sets per run
    (:func:`~qpguide.guidance.registry.batch_options`: ``c1``, so ``exact``
    without ``a_max``) on the kinematic plant without options; the runs of a
    batch share everything but the start pose, the gains ``Kr``, ``Kphi``, the
    capacity ``c1`` and the controller label.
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


def execute_batch(specs: Sequence[RunSpec]) -> list[RunOutcome]:
    """Run ``specs`` (one :func:`batch_key`) as one batch; an exception is never raised.

    Each outcome is the one :func:`execute` gives its run, bit for bit, with
    ``"batch_size"`` and an equal share of the batch's wall time; if the batch
    raises, every run is executed alone.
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
    texts = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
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
    """Run ``i`` of a batch as :func:`execute` records it (``wall_time`` set by the caller).

    The batch's warnings are recorded with each of its runs (a batch has one
    command path; which run a warning came from is not known).
    """
    record: dict[str, Any] = {**spec.description(), "fingerprint": spec.fingerprint(),
                              "status": "ok", "error": "", "traceback": "",
                              "metrics": _jsonable_metrics(metrics), "batch_size": len(batch)}
    npz = None
    if full:
        result = batch.result(i)
        result.meta.update(run_id=spec.run_id, fingerprint=record["fingerprint"],
                           label=spec.controller.label, reference=spec.reference.name,
                           initial=spec.initial.name, plant_label=spec.plant.name)
        npz = series_bytes(result, spec.series)
        if gap:
            record["gap"] = _gap_record(spec, robot, result)
    record["warnings"] = warning_texts
    return RunOutcome(spec.run_id, record, npz)


def execute_work(item: Sequence[RunSpec]) -> list[RunOutcome]:
    """Run one item of work: one run (:func:`execute`) or a batch (:func:`execute_batch`)."""
    if len(item) == 1:
        return [execute(item[0])]
    return execute_batch(item)


def plan_work(specs: Sequence[RunSpec], workers: int) -> list[tuple[RunSpec, ...]]:
    """The items of work of ``specs``: batches of runs that share a :func:`batch_key`,
    single runs for the rest.

    A group is split into about equal batches of at most :data:`MAX_BATCH`
    runs, at least one per worker (so ``--jobs 2`` shares a group between
    two workers) and of at least :data:`MIN_BATCH` runs; groups smaller than
    that run one by one. Batches come first, in the order of their first run.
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
    """Where the paper's law leaves the most of the bound unused, wheel by wheel.

    Replays the run's states through ``sigma`` and ``exact``
    (:func:`qpguide.analysis.gap.largest_gap`); the text goes into the run's
    record, so the report can show it without importing a controller.
    """
    from qpguide.analysis.gap import largest_gap

    kr = np.array(spec.kr) if isinstance(spec.kr, tuple) else spec.kr
    try:
        g = largest_gap(robot, result, spec.reference.build(robot), spec.priority, kr, spec.kphi)
    except Exception as exc:  # noqa: BLE001 - an explanation must not fail the run
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"t": g.t, "priority": g.priority, "sigma_bound_use": g.sigma_bound_use,
            "exact_bound_use": g.exact_bound_use, "text": g.describe()}


def _jsonable_metrics(m: RunMetrics) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in m.as_dict().items():
        out[k] = v if isinstance(v, str) else (int(v) if isinstance(v, int) else float(v))
    return out
