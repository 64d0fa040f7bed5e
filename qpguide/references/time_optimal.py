"""Time-optimal references through waypoints under the wheel limits, with toppra."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import InvalidInputError, OptionError
from qpguide.references.sampled import SampledReference, from_samples

if TYPE_CHECKING:
    from qpguide.robot.model import Robot

__all__ = ["time_optimal", "wheel_speeds", "SPEED_MARGIN", "CHECK_DENSITY", "REFINE_WITHIN",
           "REFINED_PEAKS", "GRID_POINTS", "SAMPLE_STEP", "SUBDIVISIONS", "END_SUBDIVISIONS"]

Array = NDArray[np.float64]

SPEED_MARGIN = 1e-4
"""Fraction of the wheel bound the reference's largest wheel speed stays below."""

CHECK_DENSITY = 16
"""Evaluation points per sample interval of the check of the fitted reference."""

REFINE_WITHIN = 0.01
"""The check refines the grid maxima of the wheel load within this fraction of the largest,
at most :data:`REFINED_PEAKS` of them."""

REFINED_PEAKS = 20

GRID_POINTS = 400
"""Grid points of toppra's discretisation of the path (at least 50 per waypoint interval)."""

SAMPLE_STEP = 0.005
"""Largest time step [s] between the samples the reference is fitted to."""

SUBDIVISIONS = 16
"""Samples per interval of toppra's grid, at least (:func:`_sample_times`)."""

END_SUBDIVISIONS = 256
"""Samples in the first and the last interval, where the profile leaves and reaches rest."""


def wheel_speeds(robot: Robot, rdot: Array, phi: Array, phidot: Array) -> Array:
    """``J xi`` (n, N) of world-frame velocities ``rdot`` (n, 2), headings and rates (n,).

    The body twist is ``xi = (R(phi)^T rdot, phidot)`` (docs/method.md section 2).
    """
    c, s = np.cos(phi), np.sin(phi)
    body = np.column_stack([c * rdot[:, 0] + s * rdot[:, 1], -s * rdot[:, 0] + c * rdot[:, 1],
                            phidot])
    out: Array = body @ robot.J.T
    return out


class _WheelPath:
    """The geometric path as toppra sees it: the wheel angles as functions of ``s`` (only
    the derivatives matter; order 0 is zeros, never read)."""

    def __init__(self, spline: Any, robot: Robot) -> None:
        self.spline = spline
        self.Jl = robot.Jl
        self.Ja = robot.Ja
        self.dof = robot.n_wheels
        self.path_interval = np.array([float(spline.x[0]), float(spline.x[-1])])

    def __call__(self, s: Any, order: int = 0) -> Array:
        ss = np.atleast_1d(np.asarray(s, dtype=float))
        p = self.spline(ss)
        d1 = self.spline(ss, 1)
        phi = p[:, 2]
        c, sn = np.cos(phi), np.sin(phi)
        if order == 0:
            out = np.zeros((ss.size, self.dof))
        elif order == 1:
            bx = c * d1[:, 0] + sn * d1[:, 1]
            by = -sn * d1[:, 0] + c * d1[:, 1]
            out = np.outer(bx, self.Jl[:, 0]) + np.outer(by, self.Jl[:, 1]) + np.outer(
                d1[:, 2], self.Ja)
        elif order == 2:
            d2 = self.spline(ss, 2)
            w = d1[:, 2]
            # d/ds of R(phi)^T r' = R^T r'' + phi' dR^T/dphi r'
            bx = c * d2[:, 0] + sn * d2[:, 1] + w * (-sn * d1[:, 0] + c * d1[:, 1])
            by = -sn * d2[:, 0] + c * d2[:, 1] + w * (-c * d1[:, 0] - sn * d1[:, 1])
            out = np.outer(bx, self.Jl[:, 0]) + np.outer(by, self.Jl[:, 1]) + np.outer(
                d2[:, 2], self.Ja)
        else:
            raise ValueError(f"order {order} not available")
        return out if np.ndim(s) else out[0]


def _waypoints(waypoints: ArrayLike) -> Array:
    try:
        w = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("waypoints: must be an (n, 3) array of x [m], y [m], phi [rad]"
                                ) from None
    if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
        raise InvalidInputError(f"waypoints: must be an (n, 3) array of x [m], y [m], phi "
                                f"[rad] with n >= 2, got shape {w.shape}")
    bad = np.flatnonzero(~np.isfinite(w).all(axis=1))
    if bad.size:
        r = int(bad[0])
        raise InvalidInputError(f"waypoints: row {r}: {w[r].tolist()} is not finite; give "
                                "finite x, y, phi")
    w = w.copy()
    w[:, 2] = np.unwrap(w[:, 2])
    return w


def _acceleration_bound(robot: Robot, acceleration: Any, traction: bool) -> Array | None:
    """Per-wheel acceleration limits [rad/s^2]: the given ones, the traction ones, or both."""
    from qpguide.limits import acceleration_limit, traction_acceleration_limit

    bounds = []
    if acceleration is not None:
        try:
            limit = acceleration_limit(acceleration, robot)
        except OptionError as exc:  # it names its own argument, a_max
            raise OptionError(f"acceleration: {str(exc).split(': ', 1)[-1]}") from None
        assert limit is not None
        bounds.append(limit.a_max)
    if validate.boolean("traction", traction):
        bounds.append(traction_acceleration_limit(robot))
    if not bounds:
        return None
    return np.minimum.reduce(bounds)


def _timing(ss: Array, sd: Array) -> tuple[Array, Array]:
    """Grid times and path accelerations of a profile with constant ``sddot`` per interval."""
    ds = np.diff(ss)
    dt = 2.0 * ds / (sd[:-1] + sd[1:])
    acc = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    return np.concatenate([[0.0], np.cumsum(dt)]), acc


def _sample_times(grid_t: Array) -> Array:
    """Toppra's grid times, each interval cut into :data:`SUBDIVISIONS` (the first and the
    last :data:`END_SUBDIVISIONS`) or more equal parts of at most :data:`SAMPLE_STEP`, so
    that the spline follows the profile's acceleration jumps instead of overshooting."""
    steps = np.diff(grid_t)
    parts = np.maximum(SUBDIVISIONS, np.ceil(steps / SAMPLE_STEP)).astype(int)
    parts[[0, -1]] = np.maximum(parts[[0, -1]], END_SUBDIVISIONS)
    pieces = [grid_t[i] + steps[i] * np.arange(parts[i]) / parts[i] for i in range(steps.size)]
    out: Array = np.concatenate([*pieces, grid_t[-1:]])
    return out


def _path_position(times: Array, grid_t: Array, ss: Array, sd: Array, acc: Array) -> Array:
    """``s(t)`` of the constant-acceleration profile at ``times``."""
    i = np.clip(np.searchsorted(grid_t, times, side="right") - 1, 0, ss.size - 2)
    tau = times - grid_t[i]
    s: Array = np.minimum(ss[i] + sd[i] * tau + 0.5 * acc[i] * tau * tau, ss[i + 1])
    return s


def _largest_load(robot: Robot, ref: SampledReference, bound: Array, n: int) -> float:
    """``max_t max_j |J xi_d(t)|_j / bound_j`` of ``ref`` (``n`` sample intervals), on a
    grid :data:`CHECK_DENSITY` times finer, refined about its largest maxima."""
    from scipy.optimize import minimize_scalar

    def load(times: Array) -> Array:
        _, rdot, phi, phidot = ref.samples(times)
        out: Array = np.max(np.abs(wheel_speeds(robot, rdot, phi, phidot)) / bound, axis=1)
        return out

    grid = np.linspace(0.0, ref.duration, CHECK_DENSITY * n + 1)
    values = load(grid)
    top = float(values.max())
    peaks = [k for k in range(1, grid.size - 1)
             if values[k] >= values[k - 1] and values[k] >= values[k + 1]
             and values[k] >= (1.0 - REFINE_WITHIN) * top]
    peaks = sorted(peaks, key=lambda k: -values[k])[:REFINED_PEAKS]
    for k in peaks:
        best = minimize_scalar(lambda t: -float(load(np.array([t]))[0]),
                               bounds=(float(grid[k - 1]), float(grid[k + 1])),
                               method="bounded", options={"xatol": 1e-10 * ref.duration})
        top = max(top, -float(best.fun))
    return top


def _largest_acceleration_load(robot: Robot, ref: SampledReference, limit: Array,
                               n: int) -> float:
    """``max_t max_j |d/dt (J xi_d(t))_j| / limit_j`` of ``ref`` at the samples (the
    extremes of the spline's piecewise-linear second derivative) and :data:`CHECK_DENSITY`
    times finer; ``d/dt xi = (R^T rddot - phidot S R^T rdot, phiddot)``, ``S`` the rotation
    by +90 deg."""
    grid = np.union1d(ref.times, np.linspace(0.0, ref.duration, CHECK_DENSITY * n + 1))
    pose, vel, acc = ref.spline(grid), ref.spline(grid, 1), ref.spline(grid, 2)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    bx, by = c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1]
    w = vel[:, 2]
    body = np.column_stack([c * acc[:, 0] + s * acc[:, 1] + w * by,
                            -s * acc[:, 0] + c * acc[:, 1] - w * bx, acc[:, 2]])
    return float(np.max(np.abs(body @ robot.J.T) / limit))


def time_optimal(robot: Robot, waypoints: ArrayLike, *, speed_fraction: float = 0.8,
                 acceleration: float | ArrayLike | None = None, traction: bool = False,
                 hold_last: bool = True) -> SampledReference:
    """The fastest reference through ``waypoints`` within the wheel limits.

    The waypoints ``(x, y, phi)`` are joined by a C2 cubic spline in a path parameter
    ``s`` (the chord length of ``(x, y, l phi)``, ``l`` the robot's largest wheel distance
    from its centre, so that a pure turn advances ``s`` too), timed by toppra's
    reachability analysis (TOPP-RA) with the wheel angles as joints, ``q'(s) = Jl
    R(phi)^T r'(s) + Ja phi'(s)`` (docs/method.md section 2). The timed path is sampled
    (:data:`SUBDIVISIONS` times per grid interval) and fitted by
    :func:`~qpguide.references.sampled.from_samples`; since toppra enforces the limits at
    its grid points only, the fit's wheel loads are checked :data:`CHECK_DENSITY` times
    finer and its time axis stretched so that the largest is ``1 - SPEED_MARGIN`` of the
    bound. The reference starts and ends at rest.

    Parameters
    ----------
    robot : Robot
        The robot whose wheels bound the reference.
    waypoints : (n, 3) array_like
        Poses ``x`` [m], ``y`` [m], ``phi`` [rad] the path passes through, in
        order, ``n >= 2``; the heading is unwrapped.
    speed_fraction : float
        In (0, 1]: every wheel stays within ``speed_fraction * qdot_max_j``
        (the rest is left to the feedback; eqs. (36)-(37) ask for 1/2).
    acceleration : float or (N,) array_like, optional
        Wheel acceleration limits [rad/s^2], one or one per wheel.
    traction : bool
        Also bound the wheel accelerations by the traction limit
        (:func:`~qpguide.limits.traction_acceleration_limit`; needs the
        model's ``[dynamics]``).
    hold_last : bool
        Hold the last waypoint at rest after the end (the reference ends at
        rest either way), as for :func:`~qpguide.references.from_samples`.

    Returns
    -------
    SampledReference
        ``duration`` is the time the path takes.

    Raises
    ------
    InvalidInputError
        Waypoints that are not an (n, 3) finite array, or two consecutive
        equal poses.
    OptionError
        A bad limit option, or toppra finds no parametrisation.
    """
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    from scipy.interpolate import CubicSpline

    robot.require_regular()
    w = _waypoints(waypoints)
    frac = validate.number("speed_fraction", speed_fraction, lo=0.0, hi=1.0, lo_open=True)
    alim = _acceleration_bound(robot, acceleration, traction)
    scale = max(math.hypot(*wh.position) for wh in robot.wheels)
    steps = np.diff(w, axis=0) * np.array([1.0, 1.0, scale])
    ds = np.linalg.norm(steps, axis=1)
    same = np.flatnonzero(ds <= 1e-9 * max(1.0, float(ds.max())))
    if same.size:
        r = int(same[0])
        raise InvalidInputError(f"waypoints: rows {r} and {r + 1} are the same pose "
                                f"{w[r].tolist()}; drop the repeated row")
    bound = frac * np.asarray(robot.qdot_max, dtype=float)
    constraints: list[Any] = [constraint.JointVelocityConstraint(np.column_stack([-bound,
                                                                                  bound]))]
    if alim is not None:
        constraints.append(constraint.JointAccelerationConstraint(np.column_stack([-alim,
                                                                                   alim])))
    toppra.setup_logging("WARNING")
    # The path stops where it goes back on itself (a cusp): one timed segment per leg.
    cusps = [i + 1 for i in range(len(steps) - 1) if float(steps[i] @ steps[i + 1]) < 0.0]
    all_times: list[Array] = []
    all_poses: list[Array] = []
    t0 = 0.0
    for a, b in zip([0, *cusps], [*cusps, len(w) - 1], strict=True):
        leg = w[a:b + 1]
        knots = np.concatenate([[0.0], np.cumsum(ds[a:b])])
        spline = CubicSpline(knots, leg, axis=0)  # not-a-knot; a line or a parabola for 2, 3
        gridpoints = np.linspace(0.0, knots[-1], max(GRID_POINTS, 50 * (len(leg) - 1) + 1))
        instance = algo.TOPPRA(constraints, _WheelPath(spline, robot), gridpoints=gridpoints,
                               solver_wrapper="seidel")
        _, sd, _ = instance.compute_parameterization(0.0, 0.0)
        if sd is None or not np.all(np.isfinite(sd)):
            raise OptionError("time_optimal: toppra found no parametrisation of the path "
                              "within the limits; check the acceleration limits and the "
                              "waypoints")
        sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
        grid_t, acc = _timing(gridpoints, sd)
        times = _sample_times(grid_t)
        poses = spline(_path_position(times, grid_t, gridpoints, sd, acc))
        poses[-1] = leg[-1]
        skip = 1 if all_times else 0  # a leg starts where the previous one stopped
        all_times.append(t0 + times[skip:])
        all_poses.append(poses[skip:])
        t0 += float(grid_t[-1])
    times = np.concatenate(all_times)
    poses = np.concatenate(all_poses)
    n = times.size - 1
    ref = from_samples(times, poses[:, 0], poses[:, 1], poses[:, 2], hold_last=hold_last,
                       source="time_optimal")
    # Scaling time by `stretch` divides the wheel speeds by it and their accelerations by its
    # square: the smallest stretch that keeps both within (1 - SPEED_MARGIN) of their bounds.
    stretch = _largest_load(robot, ref, bound, n) / (1.0 - SPEED_MARGIN)
    if alim is not None:
        stretch = max(stretch, math.sqrt(_largest_acceleration_load(robot, ref, alim, n)
                                         / (1.0 - SPEED_MARGIN)))
    times = times * stretch
    times[0] = 0.0
    return from_samples(times, poses[:, 0], poses[:, 1], poses[:, 2], hold_last=hold_last,
                        source="time_optimal")
