"""Closed-loop simulation of a guidance law on a plant: :func:`simulate`."""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpguide import validate
from qpguide.errors import NonFiniteInputError, OptionError, SizeLimitError
from qpguide.guidance.base import GuidanceLaw
from qpguide.references import Reference, RefSample
from qpguide.robot.model import Robot
from qpguide.sim.plants import Plant, make_plant
from qpguide.sim.plants.base import PlantRun
from qpguide.sim.recorder import Recorder
from qpguide.sim.result import SimResult
from qpguide.tasks import wrap_angles

__all__ = ["simulate", "step_count", "MAX_STEPS", "MAX_SAMPLES", "errors_between"]

MAX_STEPS = 10_000_000
"""Most guidance steps (``duration / dt``) one :func:`simulate` run accepts (about a minute
of the fastest law; more is a ``dt`` or a ``duration`` in the wrong unit)."""

MAX_SAMPLES = 50_000_000
"""Most ``steps x wheels`` samples one run records (400 MB per array)."""


def step_count(duration: float, dt: float) -> int:
    """Number of guidance steps of ``duration`` [s] at period ``dt`` [s]; an
    :class:`OptionError` unless both are finite and > 0 and ``dt`` divides ``duration``."""
    validate.positive("duration", duration, "s")
    validate.positive("dt", dt, "s")
    if not duration / dt <= MAX_STEPS + 0.5:  # before round(), which overflows on inf
        raise SizeLimitError(f"duration {duration} s at dt = {dt} s is {duration / dt:.3g} "
                             f"guidance steps, more than MAX_STEPS = {MAX_STEPS}; raise dt or "
                             "shorten the duration")
    n = validate.whole_multiple(duration, dt, tol=1e-9 * max(1.0, duration), minimum=1)
    if n is None:
        raise OptionError(f"duration {duration} s is not a whole number of steps dt = {dt} s; "
                          "choose dt that divides the duration")
    return n


def simulate(robot: Robot, controller: GuidanceLaw, reference: Reference,
             pose0: Sequence[float], duration: float, dt: float = 0.01, *,
             plant: str | Plant = "kinematic", lowlevel: Any = None,
             **plant_options: Any) -> SimResult:
    """Simulate ``controller`` tracking ``reference`` from ``pose0``.

    Parameters
    ----------
    robot : Robot
        The plant's robot (the controller may hold its own model of it).
    controller : GuidanceLaw
        Any controller of the registry; :meth:`~GuidanceLaw.start_run` is
        called first with ``dt``.
    reference : callable
        ``t -> RefSample``.
    pose0 : (3,) sequence of float
        Initial pose ``(x, y, phi)`` [m, m, rad]; the robot starts at rest.
    duration : float
        Simulated time [s], a whole number of ``dt``.
    dt : float
        Guidance period [s]; the command is held over each period.
    plant : {"kinematic", "dynamic", "mujoco"} or Plant
        A plant name (its options follow as keywords), or a plant object built for
        ``robot`` (:func:`~qpguide.sim.plants.make_plant`), reusable across runs.
    lowlevel : str or LowLevelController, optional
        Low-level loop of a motor-driven plant (``"pid"``, ``"computed_torque"``).
    **plant_options
        Options of the plant (e.g. ``pose_noise``, ``delay``, ``feedback``).

    Returns
    -------
    SimResult
        A motor-driven plant's ``meta`` also holds the largest errors over every
        low-level period of the run and when they occur (:func:`errors_between`),
        which :func:`~qpguide.metrics.compute_metrics` takes.

    Raises
    ------
    OptionError
        A bad step, duration or plant option (:class:`UnknownOptionError`
        for an unknown one).
    NonFiniteInputError
        A non-finite initial pose.
    """
    n = step_count(duration, dt)
    if n * robot.n_wheels > MAX_SAMPLES:
        raise SizeLimitError(f"duration {duration} s at dt = {dt} s is {n} steps x "
                             f"{robot.n_wheels} wheels = {n * robot.n_wheels} samples per "
                             f"recorded signal, more than MAX_SAMPLES = {MAX_SAMPLES}; raise dt "
                             "or shorten the duration")
    try:
        x, y, phi = (float(v) for v in pose0)
    except (TypeError, ValueError):
        raise OptionError(f"pose0: must be 3 numbers (x [m], y [m], phi [rad]), got "
                          f"{pose0!r}") from None
    if not all(math.isfinite(v) for v in (x, y, phi)):
        raise NonFiniteInputError(f"pose0: must be finite, got {tuple(pose0)}")
    if isinstance(plant, Plant):
        if lowlevel is not None or plant_options:
            raise OptionError("simulate: with a plant object, give its options when building "
                              "it, not to simulate")
        if plant.robot is not robot:
            raise OptionError(f"simulate: the plant was built for robot '{plant.robot.name}', "
                              f"not for the robot '{robot.name}' passed here; pass its robot")
        physics = plant
    else:
        options = dict(plant_options)
        if lowlevel is not None:
            options["lowlevel"] = lowlevel
        physics = make_plant(plant, robot, **options)
    run = physics.start((x, y, phi), dt, n)
    rec = Recorder(n, robot.n_wheels, len(controller.task_names))
    controller.start_run(dt)
    _loop(n, dt, controller, reference, run, rec)
    meta, signals = run.finish()
    between = signals.pop("pose_between", None)
    if between is not None:
        meta = {**meta, **errors_between(reference, between, dt)}
    return rec.result(robot, controller, reference, dt, meta, signals)


def errors_between(reference: Reference, poses: np.ndarray, dt: float) -> dict[str, float]:
    """The largest errors of a run on the plant's own time grid, and when they occur.

    ``poses`` ``(K, P, 3)``: the true pose at the end of each of the ``P`` periods of every
    guidance step of ``dt`` [s], ``poses[k, j]`` at ``t_k + (j + 1) dt / P``; the reference
    is sampled there (at once by its ``samples(times)`` where it has one). Returns
    ``peak_e_r_between`` (``max |r_d - r|`` [m]), ``peak_e_phi_between`` (``max
    |wrap(phi_d - phi)|`` [rad]) and their ``..._time`` [s] (NaN for a run of no steps).
    """
    K, P = poses.shape[0], poses.shape[1]
    times = (np.arange(K, dtype=float)[:, None] * dt
             + np.arange(1, P + 1, dtype=float)[None, :] * (dt / P)).ravel()
    if times.size == 0:
        return {k: math.nan for k in ("peak_e_r_between", "peak_e_r_between_time",
                                      "peak_e_phi_between", "peak_e_phi_between_time")}
    sample = getattr(reference, "samples", None)
    if callable(sample):
        r, _, phi, _ = sample(times)
        r, phi = np.asarray(r, dtype=float), np.asarray(phi, dtype=float)
    else:
        r = np.empty((times.size, 2))
        phi = np.empty(times.size)
        for i, t in enumerate(times.tolist()):
            s = reference(t)
            r[i] = s.r
            phi[i] = s.phi
    flat = poses.reshape(-1, 3)
    e_r = np.hypot(r[:, 0] - flat[:, 0], r[:, 1] - flat[:, 1])
    e_phi = np.abs(wrap_angles(phi - flat[:, 2]))
    kr, kp = int(np.argmax(e_r)), int(np.argmax(e_phi))
    return {"peak_e_r_between": float(e_r[kr]), "peak_e_r_between_time": float(times[kr]),
            "peak_e_phi_between": float(e_phi[kp]), "peak_e_phi_between_time": float(times[kp])}


def _loop(n: int, dt: float, controller: GuidanceLaw, reference: Reference, run: PlantRun,
          rec: Recorder) -> None:
    """The ``n`` guidance steps: measure, command (timed), record, advance, record (every name
    bound to a local first: the overhead per step)."""
    clock = time.perf_counter
    command = controller.command
    measured_pose = run.measured_pose
    advance = run.advance
    ndarray = np.ndarray
    row, unreported = rec.command_sinks()
    twists, qdots = rec.state_sinks()
    pack_row = rec.pack_row
    record_twist = not run.rigid_twist
    sees_truth = run.measures_truth
    no_sample = _NO_SAMPLE
    for k in range(n):
        true_pose = run.pose
        pose = true_pose if sees_truth else measured_pose()
        t = k * dt
        t0 = clock()
        q = command(t, pose, reference)
        elapsed = clock() - t0
        values = q.tolist() if type(q) is ndarray else list(q)  # a copy: q may be reused
        inputs = controller.inputs
        if inputs is not None and inputs[0] == t:
            sample = inputs[2]
        else:
            sample = no_sample
            unreported(k)
        try:
            r, rdot, phi, phidot = sample
            row(pack_row(*true_pose, *values, *controller.weights, *controller.capacities,
                         controller.saturated, elapsed, *r, *rdot, phi, phidot))
        except (struct.error, TypeError, ValueError) as exc:
            raise _bad_report(controller, values, rec.n_wheels, rec.n_tasks, k) from exc
        advance(k, q)
        if record_twist:
            twists(list(run.twist))
        qdot = run.qdot
        if qdot is not None:
            qdots(qdot)
    rec.final_pose(run.pose)


_NO_SAMPLE = RefSample((math.nan, math.nan), (math.nan, math.nan), math.nan, math.nan)
"""What the loop records for an instant whose reference sample the law did not report."""


def _bad_report(controller: GuidanceLaw, values: list[Any], n_wheels: int, n_tasks: int,
                k: int) -> ValueError:
    """The error for a step whose command or reports do not fit the recorder's row."""
    name = controller.name or type(controller).__name__
    for what in ("weights", "capacities"):
        value = getattr(controller, what)
        if not _numbers(value, n_tasks):
            return ValueError(f"{name}: weights and capacities must have {n_tasks} entries "
                              f"(one per task) at every step; at step {k} {what} = {value!r}")
    if not isinstance(controller.saturated, bool | np.bool_):
        return ValueError(f"{name}: saturated must be True or False; at step {k} it is "
                          f"{controller.saturated!r}")
    if not _numbers(values, n_wheels):
        return ValueError(f"{name}: every command must have {n_wheels} wheel speeds (one per "
                          f"wheel), as numbers; at step {k} it is {values!r}")
    return ValueError(f"{name}: step {k}: the reference sample the law reports (inputs = "
                      f"{controller.inputs!r}) must be (r, rdot, phi, phidot) of numbers, r "
                      "and rdot of 2 entries each")


def _numbers(value: Any, size: int) -> bool:
    """Whether ``value`` is ``size`` real numbers."""
    try:
        return len(value) == size and all(isinstance(v, int | float | np.number)
                                          for v in value)
    except TypeError:
        return False
