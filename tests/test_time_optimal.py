"""Time-optimal references through waypoints: on the wheel bound, never above it, faster."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from qpguide.errors import InvalidInputError
from qpguide.limits import traction_acceleration_limit
from qpguide.references import SampledReference, time_optimal
from qpguide.references.time_optimal import GRID_POINTS
from qpguide.robot.model import Robot
from tests.factories import volksbot

ROBOT = volksbot()
FRACTION = 0.8


def _wheel_load(robot: Robot, ref: SampledReference, n: int = 20001
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, ``max_j |J xi_d|_j / (fraction qdot_max_j)`` and the path speed.

    The path speed is ``|(rdot, l phidot)|``, ``l`` the largest wheel distance.

    Written out here from the body twist ``xi = (R(phi)^T rdot, phidot)``, not from the module.
    """
    ts = np.linspace(0.0, ref.duration, n)
    _, rdot, phi, phidot = ref.samples(ts)
    c, sn = np.cos(phi), np.sin(phi)
    xi = np.stack([c * rdot[:, 0] + sn * rdot[:, 1], -sn * rdot[:, 0] + c * rdot[:, 1], phidot])
    load = np.max(np.abs(robot.J @ xi) / (FRACTION * robot.qdot_max)[:, None], axis=0)
    scale = max(math.hypot(*w.position) for w in robot.wheels)
    speed = np.sqrt(rdot[:, 0] ** 2 + rdot[:, 1] ** 2 + (scale * phidot) ** 2)
    return ts, load, speed


def test_the_dense_check_agrees_with_calling_the_reference() -> None:
    ref = time_optimal(ROBOT, [(0.0, 0.0, 0.0), (1.0, 0.5, 1.0), (2.0, 0.0, -0.5)])
    ts, load, _ = _wheel_load(ROBOT, ref, 101)
    for t, value in zip(ts, load, strict=True):
        s = ref(float(t))
        c, sn = math.cos(s.phi), math.sin(s.phi)
        xi = np.array([c * s.rdot[0] + sn * s.rdot[1], -sn * s.rdot[0] + c * s.rdot[1],
                       s.phidot])
        assert float(np.max(np.abs(ROBOT.J @ xi) / (FRACTION * ROBOT.qdot_max))) == (
            pytest.approx(value, rel=1e-9, abs=1e-12))


def _constant_speed_duration(ts: np.ndarray, load: np.ndarray, speed: np.ndarray) -> float:
    """The duration of the same path at the constant path speed that meets the bound.

    At path speed ``v`` a point loads the wheels ``load / speed * v``; the constant speed is
    the one whose worst point is at the bound, and the path length is ``int speed dt``.
    """
    length = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(ts)))
    moving = speed > 1e-3 * speed.max()
    return length * float(np.max(load[moving] / speed[moving]))


def _reverses(w: np.ndarray) -> bool:
    """Whether the path of ``w`` goes back on itself (a cusp of the spline through it)."""
    scale = max(math.hypot(*wh.position) for wh in ROBOT.wheels)
    d = np.diff(w, axis=0) * np.array([1.0, 1.0, scale])
    for a, b in zip(d[:-1], d[1:], strict=True):
        if float(a @ b) < 0.0:
            return True
    return False


waypoint = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-3.0, 3.0))


@settings(max_examples=15, deadline=None)
@given(st.lists(waypoint, min_size=2, max_size=5))
@example([(0.0, 0.0, 0.0), (1.0, 0.5, 1.0), (2.0, 0.0, -0.5), (2.5, 1.0, 0.3)])
@example([(0.0, 0.0, 0.0), (0.0, 0.0, 1.5)])  # a turn on the spot
@example([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)])  # a straight line
@example([(0.0, 1.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)])  # there and back
@example([(0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)])  # a turn there and back
def test_the_reference_rides_the_wheel_bound(points: list[tuple[float, float, float]]) -> None:
    """On the bound within 1e-3, never above it; faster than constant speed where that is
    not already optimal.

    Where the wheel load per unit path speed is the same all along (a turn on the spot, a
    straight line), constant speed is the optimum but for its instant start and stop; the
    time-optimal reference starts and stops at rest, within one interval of toppra's grid
    at each end, so there it is within 2/GRID_POINTS plus the fitted spline's stretch of it.
    Where the waypoints go back on themselves the reference stops and reverses (a cusp),
    which the constant speed passes at once: the bound is checked there, not the duration.
    """
    w = np.array(points)
    d = np.diff(w, axis=0)
    assume(np.all(np.linalg.norm(d, axis=1) > 0.05))
    ref = time_optimal(ROBOT, w, speed_fraction=FRACTION)
    ts, load, speed = _wheel_load(ROBOT, ref)
    assert load.max() <= 1.0
    assert load.max() >= 1.0 - 1e-3
    end = ref(ref.duration)
    assert end.r == pytest.approx(tuple(w[-1, :2]), abs=1e-12)
    assert math.remainder(end.phi - w[-1, 2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    constant = _constant_speed_duration(ts, load, speed)
    moving = speed > 0.1 * speed.max()
    per_speed = load[moving] / speed[moving]
    if _reverses(w):
        return
    if per_speed.min() < 0.95 * per_speed.max():
        assert ref.duration < constant
    else:
        assert ref.duration < constant * (1.0 + 2.0 / GRID_POINTS + 1e-3)


def test_it_starts_and_ends_at_rest_and_holds() -> None:
    w = [(0.0, 0.0, 0.0), (1.0, 1.0, 0.5), (2.0, 0.0, 0.0)]
    ref = time_optimal(ROBOT, w)
    for t in (0.0, ref.duration):
        s = ref(t)
        assert math.hypot(*s.rdot) < 1e-5 and abs(s.phidot) < 1e-5
    assert ref(ref.duration + 3.0).rdot == (0.0, 0.0)


def test_an_acceleration_limit_slows_the_reference_and_holds() -> None:
    """Within the wheel speed bound and every wheel's acceleration limit, each reached."""
    w = [(0.0, 0.0, 0.0), (1.0, 1.0, 0.5), (2.0, 0.0, 0.0)]
    free = time_optimal(ROBOT, w)
    short = [(0.0, 0.0, 0.0), (0.3, 0.0, 0.0)]  # too short to reach the speed bound
    for path, limit in ((w, 5.0), (short, 0.5), (short, 2.0), (w, None)):
        ref = time_optimal(ROBOT, path, acceleration=limit, traction=limit is None)
        a = np.full(ROBOT.n_wheels, limit) if limit else traction_acceleration_limit(ROBOT)
        ts, load, _ = _wheel_load(ROBOT, ref, 20001)
        assert load.max() <= 1.0
        # The spline's second derivative is linear between samples: its extremes are there.
        accel = _wheel_accelerations(ROBOT, ref, np.union1d(ts, ref.times))
        assert np.max(np.abs(accel) / a) <= 1.0 + 1e-3
        # One of the two bounds is reached (time-optimal), to the margin the module keeps.
        assert max(load.max(), np.max(np.abs(accel) / a)) >= 1.0 - 2e-3
        if path is w and limit:
            assert ref.duration > free.duration
    # A tighter limit takes longer on the short path, where only it binds.
    assert (time_optimal(ROBOT, short, acceleration=0.5).duration
            > time_optimal(ROBOT, short, acceleration=2.0).duration)


def _wheel_accelerations(robot: Robot, ref: SampledReference, ts: np.ndarray) -> np.ndarray:
    """``d/dt J xi_d`` from the reference's own accelerations (no differencing):
    ``xi_dot = (R^T rddot - phidot S R^T rdot, phiddot)`` with ``S = [[0, -1], [1, 0]]``."""
    out = []
    for t in ts:
        s = ref(float(t))
        (ax, ay), alpha = ref.acceleration(float(t))
        c, sn = math.cos(s.phi), math.sin(s.phi)
        bx, by = c * s.rdot[0] + sn * s.rdot[1], -sn * s.rdot[0] + c * s.rdot[1]
        dx = c * ax + sn * ay + s.phidot * by
        dy = -sn * ax + c * ay - s.phidot * bx
        out.append(robot.J @ np.array([dx, dy, alpha]))
    return np.array(out)


def test_bad_waypoints_are_refused() -> None:
    with pytest.raises(InvalidInputError, match=r"shape \(3,\)"):
        time_optimal(ROBOT, [0.0, 1.0, 2.0])
    with pytest.raises(InvalidInputError, match="rows 1 and 2 are the same pose"):
        time_optimal(ROBOT, [(0, 0, 0), (1, 0, 0), (1, 0, 0)])
    with pytest.raises(InvalidInputError, match="row 1: .* is not finite"):
        time_optimal(ROBOT, [(0, 0, 0), (1, math.nan, 0)])
    with pytest.raises(ValueError, match=r"^acceleration: must be finite and > 0"):
        time_optimal(ROBOT, [(0, 0, 0), (1, 0, 0)], acceleration=-1.0)
    with pytest.raises(ValueError, match="speed_fraction"):
        time_optimal(ROBOT, [(0, 0, 0), (1, 0, 0)], speed_fraction=1.5)
