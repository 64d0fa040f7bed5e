"""Many closed-loop runs at once: :func:`simulate_batch`.

``B`` runs of one closed-form law (:func:`~qpguide.guidance.batch.batchable`) on the
kinematic plant advance together through one loop over steps and runs
(:mod:`qpguide.sim.batch_kernel`), each run's command the law's own per-run arithmetic
(:func:`~qpguide.guidance.batch.run_command`), so that each run equals
:func:`~qpguide.sim.simulate.simulate` from its start, bit for bit
(``tests/test_batch.py``; memory and speed: ``docs/performance.md``).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.errors import NonFiniteInputError, OptionError, SizeLimitError
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.batch import BatchLaw, overflow_error
from qpguide.references import Reference, RefSample
from qpguide.robot.model import Robot
from qpguide.sim.plants import IDEAL_PLANT
from qpguide.sim.recorder import run_meta
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import step_count
from qpguide.tasks import wrap_angles
from qpguide.util.atomic import atomic_write
from qpguide.util.jit import specialise

__all__ = ["simulate_batch", "BatchResult", "StoredBatch", "RECORD_MODES", "KERNELS",
           "MAX_BATCH_SAMPLES", "CHUNK_BYTES", "run_result"]

Array = NDArray[np.float64]

RECORD_MODES = ("full", "metrics")
"""What :func:`simulate_batch` keeps: every series, or only the metrics' (:class:`BatchResult`)."""

KERNELS = ("numpy", "numba")
"""Who runs the loop of :func:`simulate_batch` (``kernel=``)."""

MAX_BATCH_SAMPLES = 400_000_000
"""Most samples (steps x runs x series entries) one batch records, about 3.2 GB."""

CHUNK_BYTES = 128 * 2**20
"""Default size of one chunk of a batch written to disk (:func:`simulate_batch` ``out=``)."""

STORED_BATCH_KIND = "qpguide-batch"
"""``batch.json["kind"]`` of a folder of :class:`StoredBatch`."""

STORED_BATCH_FORMAT = 1
"""``batch.json["format"]``: the version of its layout."""


class _Runs:
    """What both batch types share: ``len``, the runs' results and ``solve_time``."""

    t: Array
    final_pose: Array
    step_time: Array
    record: str
    _robot: Robot
    _law: BatchLaw

    def __len__(self) -> int:
        return int(self.final_pose.shape[0])

    def _run_series(self, i: int) -> tuple[dict[str, NDArray[Any]], dict[str, Array]]:
        """Run ``i``'s own series (time first) and the reference's."""
        raise NotImplementedError

    def result(self, i: int) -> SimResult:
        """Run ``i`` as :func:`~qpguide.sim.simulate.simulate` returns it.

        Raises
        ------
        OptionError
            Only the metrics' series were recorded (``record="metrics"``).
        IndexError
            No run ``i``.
        """
        runs = len(self)
        if self.record != "full":
            raise OptionError(f"{type(self).__name__}.result: only the metrics' series were "
                              "recorded; run simulate_batch with record='full' for the time "
                              "series")
        if not -runs <= i < runs:
            raise IndexError(f"run {i} of a batch of {runs}")
        run, shared = self._run_series(i % runs)
        return run_result(self._robot, self._law, self.t, shared, run, self.step_time, runs,
                          i % runs)

    def __iter__(self) -> Iterator[SimResult]:
        for i in range(len(self)):
            yield self.result(i)

    @property
    def solve_time(self) -> Array:
        """(K, B) array: each run's share of the step's command time, ``step_time / B`` [s]."""
        runs = len(self)
        return np.broadcast_to((self.step_time / runs)[:, None], (self.step_time.size, runs))


@dataclass
class BatchResult(_Runs):
    """The runs of one :func:`simulate_batch` call.

    ``len(batch)`` runs; ``batch.result(i)`` (or iterating) gives run ``i``'s
    :class:`SimResult` (:meth:`result`). The metrics' series are kept in both modes, time
    first and a column per run (``qpguide.metrics.batch_series``).

    Attributes
    ----------
    t, e_r, e_phi, load, saturated, change_load, change_peak : arrays
        Time [s] and the metrics' series of each run, as
        :class:`qpguide.metrics.MetricSeries` defines them.
    step_time : (K,) array
        The wall time of the whole loop (all runs) over ``K`` [s].
    solve_time : (K, B) array
        Each run's share of it, ``step_time / B`` [s].
    final_pose : (B, 3) array
        Pose of each run at the end.
    record : {"full", "metrics"}
    kernel : {"numpy", "numba"}
    """

    t: Array
    e_r: Array
    e_phi: Array
    load: Array
    saturated: NDArray[np.bool_]
    change_load: Array
    change_peak: Array
    step_time: Array
    final_pose: Array
    record: str
    _robot: Robot = field(repr=False)
    _law: BatchLaw = field(repr=False)
    _series: dict[str, Array] = field(default_factory=dict, repr=False)
    kernel: str = "numpy"

    def _run_series(self, i: int) -> tuple[dict[str, NDArray[Any]], dict[str, Array]]:
        s = self._series
        run: dict[str, NDArray[Any]] = {name: np.ascontiguousarray(s[name][..., i])
                                        for name in RUN_SERIES}
        run.update(e_r=self.e_r[:, i].copy(), e_phi=self.e_phi[:, i].copy(),
                   saturated=self.saturated[:, i].copy())
        return run, {name: s[name].copy() for name in REFERENCE_SERIES}

    def series(self, name: str) -> NDArray[Any]:
        """Series ``name`` of every run, time first and runs last: one of
        :data:`METRIC_SERIES`, or with ``record="full"`` of :data:`RUN_SERIES` (else an
        :class:`OptionError`)."""
        if name in METRIC_SERIES:
            return cast(NDArray[Any], getattr(self, name))
        if name in RUN_SERIES and name in self._series:
            return self._series[name]
        raise OptionError(f"BatchResult.series: no series {name!r} in this batch; it has "
                          f"{', '.join((*METRIC_SERIES, *(RUN_SERIES if self._series else ())))}")


RUN_SERIES = ("pose", "qdot_cmd", "twist", "weights", "capacities")
"""Per-run series of a full record beyond the metrics' (time first, runs last in a
:class:`BatchResult`)."""

METRIC_SERIES = ("e_r", "e_phi", "load", "saturated", "change_load", "change_peak")
"""The per-run series the metrics are computed from (both record modes)."""

REFERENCE_SERIES = ("ref_r", "ref_rdot", "ref_phi", "ref_phidot")
"""The reference's series, shared by every run of a batch."""


def run_result(robot: Robot, law: BatchLaw, t: Array, shared: dict[str, Array],
               run: dict[str, NDArray[Any]], step_time: Array, size: int, i: int
               ) -> SimResult:
    """Run ``i`` of a batch of ``size`` as :func:`~qpguide.sim.simulate.simulate` returns it,
    from its own series ``run`` (:data:`RUN_SERIES`, ``e_r``, ``e_phi``, ``saturated``, time
    first), the reference's ``shared`` and the batch's ``step_time`` [s]."""
    controller = law.controller
    twist = run["twist"]
    options = controller.describe()
    options.update(law.gains(i))
    meta = {**run_meta(robot, controller, float(t[1] - t[0]), options), "plant": IDEAL_PLANT,
            "batch_size": size}
    return SimResult(
        t=t.copy(), pose=run["pose"], ref_r=shared["ref_r"], ref_rdot=shared["ref_rdot"],
        ref_phi=shared["ref_phi"], ref_phidot=shared["ref_phidot"], e_r=run["e_r"],
        e_phi=run["e_phi"], qdot_cmd=run["qdot_cmd"], qdot=twist @ robot.J.T,
        twist=twist, weights=run["weights"], capacities=run["capacities"],
        saturated=run["saturated"], solve_time=step_time / size,
        qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
        fallbacks=0, meta=meta, signals={},
    )


def _start_poses(poses0: ArrayLike) -> Array:
    try:
        P = np.array(poses0, dtype=float)
    except (TypeError, ValueError):
        raise OptionError("poses0: must be a (B, 3) array of start poses (x [m], y [m], "
                          "phi [rad])") from None
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 1:
        raise OptionError(f"poses0: must be a (B, 3) array of start poses with B >= 1, got "
                          f"shape {P.shape}")
    bad = ~np.isfinite(P).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise NonFiniteInputError(f"poses0[{i}]: must be finite, got {P[i].tolist()}")
    return P


def _reference_error(dt: float, ref: Array, n: int) -> int:
    """The first step whose reference sample :meth:`BatchLaw.command` refuses (the same sum,
    so the same overflow to inf), else ``n``."""
    t = np.arange(n, dtype=float) * dt
    s0 = t + ref[:n, 0] + ref[:n, 1] + ref[:n, 2] + ref[:n, 3] + ref[:n, 4] + ref[:n, 5]
    bad = np.flatnonzero(~np.isfinite(s0))
    return int(bad[0]) if bad.size else n


@overload
def simulate_batch(robot: Robot, controller: GuidanceLaw, reference: Reference,
                   poses0: ArrayLike, duration: float, dt: float = ..., *,
                   kr: ArrayLike | None = ..., kphi: ArrayLike | None = ...,
                   c1: ArrayLike | None = ..., record: str = ..., kernel: str | None = ...,
                   out: None = ..., chunk: int | None = ...) -> BatchResult: ...


@overload
def simulate_batch(robot: Robot, controller: GuidanceLaw, reference: Reference,
                   poses0: ArrayLike, duration: float, dt: float = ..., *,
                   kr: ArrayLike | None = ..., kphi: ArrayLike | None = ...,
                   c1: ArrayLike | None = ..., record: str = ..., kernel: str | None = ...,
                   out: str | Path, chunk: int | None = ...) -> StoredBatch: ...


def simulate_batch(robot: Robot, controller: GuidanceLaw, reference: Reference,
                   poses0: ArrayLike, duration: float, dt: float = 0.01, *,
                   kr: ArrayLike | None = None, kphi: ArrayLike | None = None,
                   c1: ArrayLike | None = None, record: str = "full",
                   kernel: str | None = None, out: str | Path | None = None,
                   chunk: int | None = None) -> BatchResult | StoredBatch:
    """Simulate ``B`` runs of ``controller`` on the kinematic plant at once.

    Parameters
    ----------
    robot, reference, duration, dt
        As for :func:`~qpguide.sim.simulate.simulate` (the robot also the controller's,
        the reference shared by every run and sampled once per guidance instant).
    controller : GuidanceLaw
        A closed-form law (:func:`~qpguide.guidance.batch.batchable`): its
        kernel, priority, gains and ``c1`` (where the batch gives none).
    poses0 : (B, 3) array_like
        Start poses ``(x, y, phi)`` [m, m, rad]; every run starts at rest.
    kr, kphi, c1 : array_like, optional
        Each run's ``Kr`` [1/s] (``(B,)`` or ``(B, 2, 2)``), ``Kphi`` [1/s] and ``c_1``
        (``sigma`` and ``exact``), ``(B,)`` each.
    record : {"full", "metrics"}
        ``"full"``: every series, so that :meth:`BatchResult.result` gives each run's
        :class:`SimResult` (``(8 N + 153) K B`` bytes); ``"metrics"``: only what the
        metrics need (``41 K B`` bytes).
    kernel : {"numba", "numpy"}, optional
        ``"numba"`` (``None``) compiles the loop (or loads it from numba's disk cache)
        before it is timed; ``"numpy"`` runs the same functions as plain Python, far
        slower, with the same results.
    out : str or Path, optional
        A folder to write the series to, ``chunk`` runs at a time (the memory held is one
        chunk's, plus a run's being read); a :class:`StoredBatch` is returned, its runs
        the in-memory batch's bit for bit. An existing folder is replaced only if it
        holds a stored batch (its ``batch.json``) or nothing.
    chunk : int, optional
        Runs per chunk, with ``out`` (default: as many as fit :data:`CHUNK_BYTES`, at
        least one).

    Returns
    -------
    BatchResult or StoredBatch
        :class:`StoredBatch` with ``out``.

    Raises
    ------
    OptionError
        A law without a batched form, gains of the wrong shape, a bad step, duration,
        ``record``, ``kernel`` or ``chunk`` (or ``chunk`` without ``out``), a folder
        ``out`` that holds other files, or the controller built for another robot.
    NonFiniteInputError
        A non-finite start pose or reference sample, or a command that overflows.
    SizeLimitError
        More than :data:`MAX_BATCH_SAMPLES` samples to hold at once (one chunk with
        ``out``).
    """
    if record not in RECORD_MODES:
        raise OptionError(f"record: unknown value {record!r}; use one of "
                          f"{', '.join(RECORD_MODES)}")
    if controller.robot is not robot:
        raise OptionError(f"simulate_batch: the controller was built for robot "
                          f"'{controller.robot.name}', not for '{robot.name}'")
    if chunk is not None and out is None:
        raise OptionError("chunk: only with out (the folder the chunks are written to); "
                          "give out=FOLDER, or leave chunk out for a batch in memory")
    if kernel is not None and kernel not in KERNELS:
        raise OptionError(f"kernel: unknown value {kernel!r}; use one of "
                          f"{', '.join(KERNELS)}, or None (numba)")
    which = kernel or "numba"
    n = step_count(duration, dt)
    P = _start_poses(poses0)
    B, N = P.shape[0], robot.n_wheels
    law = BatchLaw(controller, B, kr=kr, kphi=kphi, c1=c1)
    per_step = N + 20 if record == "full" else 6  # float64 samples per run-step
    size = B if out is None else _chunk_size(chunk, n, per_step, B)
    if n * size * per_step > MAX_BATCH_SAMPLES:
        raise SizeLimitError(f"simulate_batch: {size} runs x {n} steps x {per_step} series "
                             f"entries = {n * size * per_step} samples, more than "
                             f"MAX_BATCH_SAMPLES = {MAX_BATCH_SAMPLES}; record='metrics', or "
                             "out=FOLDER to write the series in chunks, or split the start "
                             "poses into smaller batches")
    refs = [reference(k * dt) for k in range(n + 1)]
    shared = {"ref_r": np.array([s.r for s in refs], dtype=float),
              "ref_rdot": np.array([s.rdot for s in refs], dtype=float),
              "ref_phi": np.array([s.phi for s in refs], dtype=float),
              "ref_phidot": np.array([s.phidot for s in refs], dtype=float)}
    if out is None:
        return _simulate(law, refs, shared, P, n, dt, record, which)
    folder = _batch_folder(Path(out))
    t = np.arange(n + 1, dtype=float) * dt
    step_time = np.zeros(n)
    final_pose = np.empty((B, 3))
    bounds = [(a, min(a + size, B)) for a in range(0, B, size)]
    for j, (a, b) in enumerate(bounds):
        part = _simulate(_law_slice(law, a, b), refs, shared, P[a:b], n, dt, record, which)
        _write_chunk(folder / _chunk_name(j), part)
        step_time += part.step_time
        final_pose[a:b] = part.final_pose
        del part
    for name, value in {"t": t, **shared, "final_pose": final_pose,
                        "step_time": step_time}.items():
        _save(folder / f"{name}.npy", value)
    doc = {"kind": STORED_BATCH_KIND, "format": STORED_BATCH_FORMAT, "runs": B,
           "steps": n, "dt": dt, "record": record, "kernel": which,
           "chunks": [{"folder": _chunk_name(j), "start": a, "stop": b}
                      for j, (a, b) in enumerate(bounds)]}
    atomic_write(folder / "batch.json", (json.dumps(doc, indent=1) + "\n").encode())
    return StoredBatch(folder, t, step_time, final_pose, record, which, bounds, robot, law,
                       shared)


def _simulate(law: BatchLaw, refs: list[RefSample], shared: dict[str, Array], P: Array,
              n: int, dt: float, record: str, which: str) -> BatchResult:
    """The runs of ``law`` from the start poses ``P``, in memory."""
    B, N = P.shape[0], law.controller.robot.n_wheels
    full = record == "full"
    out: dict[str, Any] = {"e_r": np.empty((n + 1, B)), "e_phi": np.empty((n + 1, B)),
                           "load": np.empty((n, B)), "saturated": np.empty((n, B), dtype=bool),
                           "change_load": np.empty((n, B)), "change_peak": np.empty((n, B))}
    if full:
        out.update(pose=np.empty((n + 1, 3, B)), qdot_cmd=np.empty((n, N, B)),
                   twist=np.empty((n, 3, B)), weights=np.empty((n, 4, B)),
                   capacities=np.empty((n, 4, B)))
        out["pose"][0] = P.T
    step_time, (x, y, phi) = _run_loop(law, refs, shared, n, dt, P, full, out,
                                       which == "numba")
    ref_r = shared["ref_r"]
    out["e_r"][n] = np.hypot(ref_r[n, 0] - x, ref_r[n, 1] - y)
    out["e_phi"][n] = wrap_angles(shared["ref_phi"][n] - phi)
    series: dict[str, Array] = {}
    if full:
        series = {name: out[name] for name in RUN_SERIES}
        series.update(shared)
    return BatchResult(
        t=np.arange(n + 1, dtype=float) * dt, **{name: out[name] for name in METRIC_SERIES},
        step_time=step_time, final_pose=np.stack([x, y, phi], axis=1), record=record,
        _robot=law.controller.robot, _law=law, _series=series, kernel=which)


def _chunk_size(chunk: int | None, n: int, per_step: int, runs: int) -> int:
    """Runs per chunk: ``chunk``, or as many as :data:`CHUNK_BYTES` holds."""
    if chunk is None:
        return max(1, min(runs, CHUNK_BYTES // (8 * per_step * max(n, 1))))
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise OptionError(f"chunk: must be a whole number of runs >= 1, got {chunk!r}")
    return min(int(chunk), runs)


def _law_slice(law: BatchLaw, a: int, b: int) -> BatchLaw:
    """The runs ``a:b`` of ``law`` (their gains and capacities)."""
    part = copy.copy(law)
    part.size = b - a
    for name in ("k11", "k12", "k22", "kphi", "c1"):
        setattr(part, name, getattr(law, name)[a:b])
    return part


def _chunk_name(j: int) -> str:
    return f"chunk_{j:05d}"


def _batch_folder(folder: Path) -> Path:
    """``folder``, empty or holding a stored batch (whose files are then replaced)."""
    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        raise OptionError(f"out: {folder} is not a folder; give a folder for the batch's "
                          "series (it is created if missing)")
    if folder.is_dir() and any(folder.iterdir()) and not (folder / "batch.json").is_file():
        raise OptionError(f"out: {folder} holds files but no stored batch (batch.json); "
                          "give an empty or new folder")
    if (folder / "batch.json").is_file():
        (folder / "batch.json").unlink()  # the folder is incomplete until it is written
        for old in folder.glob("chunk_*"):
            shutil.rmtree(old)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _save(path: Path, value: NDArray[Any]) -> None:
    """``value`` as ``.npy`` at ``path``, atomically (a temporary file moved over it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.save(f, value, allow_pickle=False)
    os.replace(tmp, path)


def _write_chunk(folder: Path, part: BatchResult) -> None:
    """A chunk's per-run series, runs first (a run's series is then contiguous on disk)."""
    folder.mkdir(parents=True, exist_ok=True)
    names = (*METRIC_SERIES, *(RUN_SERIES if part.record == "full" else ()))
    for name, value in ((name, part.series(name)) for name in names):
        _save(folder / f"{name}.npy", np.ascontiguousarray(np.moveaxis(value, -1, 0)))


@dataclass(eq=False)
class StoredBatch(_Runs):
    """The runs of a :func:`simulate_batch` call with ``out``: their series on disk.

    As :class:`BatchResult`, run ``i``'s series read from its chunk; :meth:`chunks` gives
    each chunk as a :class:`BatchResult`, one in memory at a time.

    Layout of the folder: ``batch.json`` (runs, steps, dt, record, kernel, and each
    chunk's folder and runs ``start:stop``), ``t.npy``, ``ref_*.npy``,
    ``final_pose.npy``, ``step_time.npy``, and ``chunk_<j>/<series>.npy``, runs first.

    Attributes
    ----------
    folder : Path
    t : (K+1,) array
    step_time : (K,) array
        Wall time of each step summed over the chunks [s].
    final_pose : (B, 3) array
    record, kernel : str
    e_r, e_phi, load, saturated, change_load, change_peak : arrays
        The metrics' series of the whole batch (:class:`BatchResult`), read from disk
        when asked (``41 K B`` bytes).
    """

    folder: Path
    t: Array = field(repr=False)
    step_time: Array = field(repr=False)
    final_pose: Array = field(repr=False)
    record: str
    kernel: str
    _bounds: list[tuple[int, int]]
    _robot: Robot = field(repr=False)
    _law: BatchLaw = field(repr=False)
    _shared: dict[str, Array] = field(repr=False)

    def __getattr__(self, name: str) -> NDArray[Any]:
        if name in METRIC_SERIES:
            return np.concatenate([np.moveaxis(self._read(j, name), 0, -1)
                                   for j in range(len(self._bounds))], axis=-1)
        raise AttributeError(f"'StoredBatch' object has no attribute {name!r}")

    @property
    def chunk_bounds(self) -> list[tuple[int, int]]:
        """Runs ``(start, stop)`` of each chunk."""
        return list(self._bounds)

    def _read(self, j: int, name: str, row: int | None = None) -> NDArray[Any]:
        """Series ``name`` of chunk ``j`` (runs first), or of its run ``row`` (time first)."""
        path = self.folder / _chunk_name(j) / f"{name}.npy"
        if row is None:
            return np.load(path, allow_pickle=False)
        return np.array(np.load(path, mmap_mode="r", allow_pickle=False)[row])

    def _run_series(self, i: int) -> tuple[dict[str, NDArray[Any]], dict[str, Array]]:
        j = next(k for k, (a, b) in enumerate(self._bounds) if a <= i < b)
        row = i - self._bounds[j][0]
        run = {name: self._read(j, name, row) for name in (*RUN_SERIES, "e_r", "e_phi",
                                                              "saturated")}
        return run, {name: v.copy() for name, v in self._shared.items()}

    def chunk(self, j: int) -> BatchResult:
        """Chunk ``j`` as a :class:`BatchResult` of its runs, read from disk (its
        ``step_time`` is the whole batch's)."""
        a, b = self._bounds[j]
        series = {name: np.moveaxis(self._read(j, name), 0, -1)
                  for name in (*METRIC_SERIES, *(RUN_SERIES if self.record == "full" else ()))}
        full = {name: series[name] for name in RUN_SERIES if name in series}
        if full:
            full.update(self._shared)
        return BatchResult(t=self.t.copy(), **{k: series[k] for k in METRIC_SERIES},
                           step_time=self.step_time, final_pose=self.final_pose[a:b],
                           record=self.record, _robot=self._robot,
                           _law=_law_slice(self._law, a, b), _series=full, kernel=self.kernel)

    def chunks(self) -> Iterator[BatchResult]:
        """Every chunk in order (:meth:`chunk`), one in memory at a time."""
        for j in range(len(self._bounds)):
            yield self.chunk(j)


def _run_loop(law: BatchLaw, refs: list[RefSample], shared: dict[str, Array], n: int,
              dt: float, P: Array, full: bool, out: dict[str, Any], compile_loop: bool
              ) -> tuple[Array, tuple[Array, Array, Array]]:
    """:func:`~qpguide.sim.batch_kernel.closed_loop`, compiled or as plain Python, on
    writable C-contiguous float64 copies of the inputs (the one signature compiled and
    cached): each step's share of its wall time (compiling or loading excluded) and the
    final poses."""
    from qpguide.sim import batch_kernel

    def f64(a: ArrayLike) -> Array:
        return np.array(a, dtype=np.float64, order="C", copy=True)

    robot = law.controller.robot
    ref = np.column_stack([shared[name] for name in REFERENCE_SERIES])
    # the first non-finite reference sample is refused when the loop reaches it: run up
    # to it, and raise its error unless a command overflowed before
    stop = _reference_error(dt, ref, n)
    x, y, phi = f64(P[:, 0]), f64(P[:, 1]), f64(P[:, 2])
    gains = (f64(g) for g in (law.k11, law.k12, law.k22, law.kphi, law.c1))
    empty3 = np.empty((0, 0, 0))
    args: tuple[Any, ...] = (
        f64(ref), stop, float(dt), x, y, phi, *gains, f64(robot.J), f64(robot.J_pinv),
        f64(robot.qdot_max), full, *(out[name] for name in METRIC_SERIES),
        *(out.get(name, empty3) for name in RUN_SERIES), batch_kernel.BLOCK)
    first = bool(law.position_first)
    loop = (batch_kernel.loop_for(law.kernel) if compile_loop
            else specialise(batch_kernel.closed_loop, law_command=law.kernel))
    loop(first, args[0], 0, *args[2:])  # compiles or loads: not timed
    t0 = time.perf_counter()
    bad_step, bad_run = loop(first, *args)
    wall = time.perf_counter() - t0
    if bad_step >= 0:
        raise overflow_error(int(bad_run))
    if stop < n:
        t, s = stop * dt, refs[stop]
        raise NonFiniteInputError(f"non-finite input at t = {t}: reference = {tuple(s)}; "
                                  "check the reference")
    return np.full(n, wall / n), (x, y, phi)
