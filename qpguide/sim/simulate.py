"""Closed-loop simulation of a guidance law on a plant."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpguide.errors import NonFiniteInputError
from qpguide.guidance.base import GuidanceLaw
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.sim.kinematic import integrate_pose
from qpguide.sim.result import SimResult
from qpguide.tasks import wrap_angle

__all__ = ["simulate", "PLANTS"]

PLANTS = ("kinematic", "dynamic")


def _steps(duration: float, dt: float) -> int:
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: must be finite and > 0 [s], got {duration}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be finite and > 0 [s], got {dt}")
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration} s is not a whole number of steps dt = {dt} s; "
                         "choose dt that divides the duration")
    return int(n)


def simulate(robot: Robot, controller: GuidanceLaw, reference: Reference,
             pose0: Sequence[float], duration: float, dt: float = 0.01, *,
             plant: str = "kinematic", lowlevel: str | None = None,
             **plant_options: Any) -> SimResult:
    """Simulate ``controller`` tracking ``reference`` from ``pose0``.

    Parameters
    ----------
    robot : Robot
        The plant's robot (the controller may hold its own model of it).
    controller : GuidanceLaw
        Any controller of the registry; it is :meth:`~GuidanceLaw.reset` first.
    reference : callable
        ``t -> RefSample``.
    pose0 : (3,) sequence of float
        Initial pose ``(x, y, phi)`` [m, m, rad].
    duration : float
        Simulated time [s], a whole number of ``dt``.
    dt : float
        Guidance period [s]; the command is held over each period.
    plant : {"kinematic", "dynamic"}
        ``"kinematic"``: the wheels realise the command instantly and the pose
        is integrated exactly for the body twist held over each step
        (:func:`~qpguide.sim.kinematic.integrate_pose`). ``"dynamic"``: rigid
        body plus DC motors with a low-level loop (see
        :mod:`qpguide.sim.dynamic`).
    lowlevel : str, optional
        Low-level loop of the dynamic plant.
    **plant_options
        Options of the dynamic plant.

    Returns
    -------
    SimResult
    """
    if plant not in PLANTS:
        raise ValueError(f"plant: unknown value {plant!r}; use one of {', '.join(PLANTS)}")
    n = _steps(duration, dt)
    x, y, phi = (float(v) for v in pose0)
    if not all(math.isfinite(v) for v in (x, y, phi)):
        raise NonFiniteInputError(f"pose0: must be finite, got {tuple(pose0)}")
    if plant == "dynamic":
        from qpguide.sim.dynamic import simulate_dynamic

        return simulate_dynamic(robot, controller, reference, (x, y, phi), n, dt,
                                lowlevel=lowlevel, **plant_options)
    if lowlevel is not None or plant_options:
        extra = ["lowlevel"] if lowlevel is not None else []
        raise TypeError(f"simulate: {', '.join(extra + sorted(plant_options))} only apply to "
                        "plant='dynamic'")
    return _simulate_kinematic(robot, controller, reference, (x, y, phi), n, dt)


def _simulate_kinematic(robot: Robot, controller: GuidanceLaw, reference: Reference,
                        pose0: tuple[float, float, float], n: int, dt: float) -> SimResult:
    controller.reset()
    N = robot.n_wheels
    Jp = robot.J_pinv
    pose = np.empty((n + 1, 3))
    qdot_cmd = np.empty((n, N))
    twist = np.empty((n, 3))
    n_tasks = len(controller.task_names)
    weights = np.empty((n, n_tasks))
    caps = np.empty((n, n_tasks))
    sat = np.empty(n, dtype=bool)
    solve = np.empty(n)
    x, y, phi = pose0
    pose[0] = pose0
    clock = time.perf_counter
    for k in range(n):
        t = k * dt
        t0 = clock()
        q = controller.command(t, (x, y, phi), reference)
        solve[k] = clock() - t0
        qdot_cmd[k] = q
        vx, vy, w = (Jp @ q).tolist()
        twist[k] = (vx, vy, w)
        weights[k] = controller.weights
        caps[k] = controller.capacities
        sat[k] = controller.saturated
        x, y, phi = integrate_pose(x, y, phi, vx, vy, w, dt)
        pose[k + 1] = (x, y, phi)
    return _assemble(robot, controller, reference, dt, pose, qdot_cmd, twist @ robot.J.T,
                     twist, weights, caps, sat, solve, {"plant": "kinematic"}, {})


def _assemble(robot: Robot, controller: GuidanceLaw, reference: Reference, dt: float,
              pose: np.ndarray, qdot_cmd: np.ndarray, qdot: np.ndarray, twist: np.ndarray,
              weights: np.ndarray, caps: np.ndarray, sat: np.ndarray, solve: np.ndarray,
              meta: dict[str, Any], signals: dict[str, np.ndarray]) -> SimResult:
    """Sample the reference, form the errors and build the :class:`SimResult`.

    Shared by the kinematic and the dynamic plant.
    """
    n = qdot_cmd.shape[0]
    t = np.arange(n + 1) * dt
    ref_r = np.empty((n + 1, 2))
    ref_rdot = np.empty((n + 1, 2))
    ref_phi = np.empty(n + 1)
    ref_phidot = np.empty(n + 1)
    for k in range(n + 1):
        s = reference(float(t[k]))
        ref_r[k] = s.r
        ref_rdot[k] = s.rdot
        ref_phi[k] = s.phi
        ref_phidot[k] = s.phidot
    e = ref_r - pose[:, :2]
    e_phi = np.array([wrap_angle(a) for a in (ref_phi - pose[:, 2])])
    full_meta = {
        "robot": robot.name,
        "robot_source": robot.source,
        "controller": controller.name,
        "priority": controller.priority if controller.uses_priority else "none",
        "dt": dt,
        "controller_options": _jsonable(controller.describe()),
    }
    full_meta.update(meta)
    return SimResult(
        t=t, pose=pose, ref_r=ref_r, ref_rdot=ref_rdot, ref_phi=ref_phi, ref_phidot=ref_phidot,
        e_r=np.hypot(e[:, 0], e[:, 1]), e_phi=e_phi, qdot_cmd=qdot_cmd, qdot=qdot, twist=twist,
        weights=weights, capacities=caps, saturated=sat, solve_time=solve,
        qdot_max=np.array(robot.qdot_max), task_names=list(controller.task_names),
        fallbacks=int(controller.fallbacks), meta=full_meta, signals=signals,
    )


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, tuple):
            out[k] = list(v)
        elif isinstance(v, int | float | str | bool) or v is None:
            out[k] = v
        else:
            out[k] = repr(v)
    return out
