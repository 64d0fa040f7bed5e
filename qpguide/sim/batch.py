"""Many closed-loop runs at once: :func:`simulate_batch`.

``B`` runs of one closed-form law (:func:`~qpguide.guidance.batch.batchable`)
on the kinematic plant, from ``B`` start poses and optionally with ``B``
sets of gains, advance together: every guidance step is a handful of numpy
operations on arrays of ``B`` entries instead of ``B`` Python calls. Each run
equals :func:`~qpguide.sim.simulate.simulate` from its start, bit for bit
(``tests/test_batch.py``): the loop is the same as there, the law
sees the true pose at ``t_k``, the command is held over the step, the body
twist is the rigid-body projection ``J^+ qdot_cmd`` and the pose moves
exactly under it (:func:`~qpguide.robot.kinematics.integrate_pose`).

The reference is sampled once per guidance instant for the whole batch.
``solve_time`` of every run is the batch's command time of the step divided
by ``B`` (the cost per run; no single run's command is timed alone).

Every run's command is the law's own per-run arithmetic, the function the
controller runs alone (:func:`~qpguide.guidance.batch.run_command`), inside
one loop over steps and runs (:mod:`qpguide.sim.batch_kernel`). ``kernel=``
says who runs that loop, with the same results bit for bit:

- ``"numba"`` (``None``, the default): compiled, the law's arithmetic
  inlined into it. The first call in a process compiles the loop, or loads it
  from numba's disk cache, before the loop is timed;
- ``"numpy"``: the same functions as plain Python (on numpy arrays), far
  slower: a check of the compiled code by another interpreter of its source
  (``tests/test_batch.py``).

The loop has no per-step time: each step's ``step_time`` is its wall time
divided by the number of steps.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.errors import NonFiniteInputError, OptionError, SizeLimitError
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.batch import BatchLaw, overflow_error
from qpguide.references import Reference, RefSample
from qpguide.robot.model import Robot
from qpguide.sim.plants import IDEAL_PLANT
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import step_count
from qpguide.tasks import wrap_angles
from qpguide.util.jsonable import jsonable

__all__ = ["simulate_batch", "BatchResult", "RECORD_MODES", "KERNELS", "MAX_BATCH_SAMPLES"]

Array = NDArray[np.float64]

RECORD_MODES = ("full", "metrics")
"""What :func:`simulate_batch` keeps: every series of a :class:`SimResult`, or only
what the metrics are computed from (:class:`BatchResult`)."""

KERNELS = ("numpy", "numba")
"""Who runs the loop of :func:`simulate_batch` (``kernel=``; module docstring)."""

MAX_BATCH_SAMPLES = 400_000_000
"""Most samples (steps x runs x series entries) one batch records, about 3.2 GB;
more is refused with the advice to record metrics only or to split the batch."""


@dataclass
class BatchResult:
    """The runs of one :func:`simulate_batch` call.

    ``len(batch)`` runs; ``batch.result(i)`` (or iterating) gives run ``i``'s
    :class:`SimResult` when every series was recorded (``record="full"``).
    The per-step series the metrics need are kept in both modes, time down
    the first axis and one column per run (``qpguide.metrics.batch_series``
    turns them into metrics).

    Attributes
    ----------
    t : (K+1,) array
        Time [s].
    e_r, e_phi : (K+1, B) arrays
        Position error norm [m] and wrapped heading error [rad] of each run.
    load : (K, B) array
        ``max_j |qdot_cmd_j| / qdot_max_j`` per step.
    saturated : (K, B) bool array
    change_load : (K, B) array
        ``sum_j |qdot_cmd[k, j] - qdot_cmd[k-1, j]| / qdot_max_j / N`` (from rest).
    change_peak : (K, B) array
        ``max_j |qdot_cmd[k, j] - qdot_cmd[k-1, j]|`` [rad/s] (from rest).
    step_time : (K,) array
        Wall time of each step's batched command [s] (all runs together);
        with the compiled kernel, which has no per-step time, the wall time
        of its whole loop (commands and plant steps) divided by ``K``.
    final_pose : (B, 3) array
        Pose of each run at the end.
    record : {"full", "metrics"}
    kernel : {"numpy", "numba"}
        The implementation that computed the runs.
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

    def __len__(self) -> int:
        return int(self.e_r.shape[1])

    @property
    def solve_time(self) -> Array:
        """(K, B) array: each run's share of the step's command time, ``step_time / B`` [s]."""
        return np.broadcast_to((self.step_time / len(self))[:, None],
                               (self.step_time.size, len(self)))

    def result(self, i: int) -> SimResult:
        """Run ``i`` as :func:`~qpguide.sim.simulate.simulate` returns it.

        Raises
        ------
        OptionError
            Only the metrics' series were recorded (``record="metrics"``).
        IndexError
            No run ``i``.
        """
        if self.record != "full":
            raise OptionError("BatchResult.result: only the metrics' series were recorded; "
                              "run simulate_batch with record='full' for the time series")
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"run {i} of a batch of {n}")
        s = self._series
        robot, law = self._robot, self._law
        controller = law.controller
        twist = np.ascontiguousarray(s["twist"][:, :, i])
        options = controller.describe()
        options.update(law.gains(i))
        meta = {
            "robot": robot.name,
            "robot_source": robot.source,
            "controller": controller.name,
            "priority": controller.priority if controller.uses_priority else "none",
            "dt": float(self.t[1] - self.t[0]),
            "controller_options": jsonable(options),
            "plant": IDEAL_PLANT,
            "batch_size": n,
        }
        return SimResult(
            t=self.t.copy(), pose=np.ascontiguousarray(s["pose"][:, :, i]),
            ref_r=s["ref_r"].copy(), ref_rdot=s["ref_rdot"].copy(),
            ref_phi=s["ref_phi"].copy(), ref_phidot=s["ref_phidot"].copy(),
            e_r=self.e_r[:, i].copy(), e_phi=self.e_phi[:, i].copy(),
            qdot_cmd=np.ascontiguousarray(s["qdot_cmd"][:, :, i]), qdot=twist @ robot.J.T,
            twist=twist, weights=np.ascontiguousarray(s["weights"][:, :, i]),
            capacities=np.ascontiguousarray(s["capacities"][:, :, i]),
            saturated=self.saturated[:, i].copy(), solve_time=self.step_time / n,
            qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
            fallbacks=0, meta=meta, signals={},
        )

    def __iter__(self) -> Iterator[SimResult]:
        for i in range(len(self)):
            yield self.result(i)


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


def _kernel(kernel: str | None) -> str:
    """The kernel ``kernel=`` selects (module docstring)."""
    if kernel is not None and kernel not in KERNELS:
        raise OptionError(f"kernel: unknown value {kernel!r}; use one of "
                          f"{', '.join(KERNELS)}, or None (numba)")
    return kernel or "numba"


def _reference_error(dt: float, ref: Array, n: int) -> int:
    """The first step whose reference sample :meth:`BatchLaw.command` refuses, else ``n``.

    The same sum as there, element by element (so the same overflow to inf).
    """
    t = np.arange(n, dtype=float) * dt
    s0 = t + ref[:n, 0] + ref[:n, 1] + ref[:n, 2] + ref[:n, 3] + ref[:n, 4] + ref[:n, 5]
    bad = np.flatnonzero(~np.isfinite(s0))
    return int(bad[0]) if bad.size else n


def simulate_batch(robot: Robot, controller: GuidanceLaw, reference: Reference,
                   poses0: ArrayLike, duration: float, dt: float = 0.01, *,
                   kr: ArrayLike | None = None, kphi: ArrayLike | None = None,
                   c1: ArrayLike | None = None, record: str = "full",
                   kernel: str | None = None) -> BatchResult:
    """Simulate ``B`` runs of ``controller`` on the kinematic plant at once.

    Parameters
    ----------
    robot : Robot
        The plant's robot (and the controller's).
    controller : GuidanceLaw
        A closed-form law (:func:`~qpguide.guidance.batch.batchable`): its
        kernel, priority, gains and ``c1`` (where the batch gives none).
    reference : callable
        ``t -> RefSample``, shared by every run.
    poses0 : (B, 3) array_like
        Start poses ``(x, y, phi)`` [m, m, rad]; every run starts at rest.
    duration : float
        Simulated time [s], a whole number of ``dt``.
    dt : float
        Guidance period [s].
    kr : (B,) or (B, 2, 2) array_like, optional
        Each run's ``Kr`` [1/s].
    kphi : (B,) array_like, optional
        Each run's ``Kphi`` [1/s].
    c1 : (B,) array_like, optional
        Each run's ``c_1`` (``sigma`` and ``exact``).
    record : {"full", "metrics"}
        ``"full"``: every series, so that :meth:`BatchResult.result` gives
        each run's :class:`SimResult` (``(8 N + 153) K B`` bytes for ``K``
        steps of ``B`` runs of ``N`` wheels); ``"metrics"``: only what the
        metrics need (``41 K B`` bytes).
    kernel : {"numba", "numpy"}, optional
        Who runs the loop (module docstring): ``"numba"`` (``None``, the
        default) compiles it; ``"numpy"`` runs it as plain Python (the same
        results, bit for bit, far slower).

    Returns
    -------
    BatchResult

    Raises
    ------
    OptionError
        A law without a batched form, gains of the wrong shape, a bad step,
        duration, ``record`` or ``kernel``, or the controller built for another
        robot.
    NonFiniteInputError
        A non-finite start pose or reference sample, or a command that
        overflows (the same error from either kernel).
    SizeLimitError
        More than :data:`MAX_BATCH_SAMPLES` samples to record.
    """
    if record not in RECORD_MODES:
        raise OptionError(f"record: unknown value {record!r}; use one of "
                          f"{', '.join(RECORD_MODES)}")
    if controller.robot is not robot:
        raise OptionError(f"simulate_batch: the controller was built for robot "
                          f"'{controller.robot.name}', not for '{robot.name}'")
    which = _kernel(kernel)
    n = step_count(duration, dt)
    P = _start_poses(poses0)
    B, N = P.shape[0], robot.n_wheels
    law = BatchLaw(controller, B, kr=kr, kphi=kphi, c1=c1)
    per_step = N + 20 if record == "full" else 6  # float64 samples per run-step
    if n * B * per_step > MAX_BATCH_SAMPLES:
        raise SizeLimitError(f"simulate_batch: {B} runs x {n} steps x {per_step} series "
                             f"entries = {n * B * per_step} samples, more than "
                             f"MAX_BATCH_SAMPLES = {MAX_BATCH_SAMPLES}; record='metrics', or "
                             "split the start poses into smaller batches")
    refs = [reference(k * dt) for k in range(n + 1)]
    ref_r = np.array([s.r for s in refs], dtype=float)
    ref_rdot = np.array([s.rdot for s in refs], dtype=float)
    ref_phi = np.array([s.phi for s in refs], dtype=float)
    ref_phidot = np.array([s.phidot for s in refs], dtype=float)
    e_r = np.empty((n + 1, B))
    e_phi = np.empty((n + 1, B))
    load = np.empty((n, B))
    saturated = np.empty((n, B), dtype=bool)
    change_load = np.empty((n, B))
    change_peak = np.empty((n, B))
    full = record == "full"
    out: dict[str, Any] = {"e_r": e_r, "e_phi": e_phi, "load": load, "saturated": saturated,
                           "change_load": change_load, "change_peak": change_peak}
    if full:
        out.update(pose=np.empty((n + 1, 3, B)), qdot_cmd=np.empty((n, N, B)),
                   twist=np.empty((n, 3, B)), weights=np.empty((n, 4, B)),
                   capacities=np.empty((n, 4, B)))
        out["pose"][0] = P.T
    step_time, (x, y, phi) = _run_loop(law, refs, ref_r, ref_rdot, ref_phi, ref_phidot, n, dt,
                                       P, full, out, which == "numba")
    e_r[n] = np.hypot(ref_r[n, 0] - x, ref_r[n, 1] - y)
    e_phi[n] = wrap_angles(ref_phi[n] - phi)
    series: dict[str, Array] = {}
    if full:
        series = {name: out[name] for name in ("pose", "qdot_cmd", "twist", "weights",
                                               "capacities")}
        series.update(ref_r=ref_r, ref_rdot=ref_rdot, ref_phi=ref_phi, ref_phidot=ref_phidot)
    return BatchResult(
        t=np.arange(n + 1, dtype=float) * dt, e_r=e_r, e_phi=e_phi, load=load,
        saturated=saturated, change_load=change_load, change_peak=change_peak,
        step_time=step_time,
        final_pose=np.stack([x, y, phi], axis=1), record=record, _robot=robot, _law=law,
        _series=series, kernel=which)


def _run_loop(law: BatchLaw, refs: list[RefSample], ref_r: Array, ref_rdot: Array,
              ref_phi: Array, ref_phidot: Array, n: int, dt: float, P: Array, full: bool,
              out: dict[str, Any], compile_loop: bool
              ) -> tuple[Array, tuple[Array, Array, Array]]:
    """The loop of :mod:`qpguide.sim.batch_kernel`, compiled or as plain Python.

    Returns each step's share of the loop's wall time (compiling or loading the loop
    excluded) and the final poses.
    """
    from qpguide.sim import batch_kernel

    robot = law.controller.robot
    ref = np.column_stack([ref_r, ref_rdot, ref_phi, ref_phidot])
    # the first non-finite reference sample is refused when the loop reaches it: run up
    # to it, and raise its error unless a command overflowed before
    stop = _reference_error(dt, ref, n)
    final, bad_step, bad_run, wall = batch_kernel.run(
        law.kernel, law.position_first, ref, stop, dt, P,
        (law.k11, law.k12, law.k22, law.kphi, law.c1), robot.J, robot.J_pinv,
        np.asarray(robot.qdot_max, dtype=float), full, out, compile_loop)
    if bad_step >= 0:
        raise overflow_error(bad_run)
    if stop < n:
        t, s = stop * dt, refs[stop]
        raise NonFiniteInputError(f"non-finite input at t = {t}: reference = {tuple(s)}; "
                                  "check the reference")
    return np.full(n, wall / n), (final[:, 0], final[:, 1], final[:, 2])
