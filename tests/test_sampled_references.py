"""Sampled references: the spline, its boundary conditions, files, bad samples, feasibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

import qpguide.references as references
from qpguide import compute_metrics, make_controller, simulate
from qpguide.errors import InvalidInputError
from qpguide.references import check_feasibility, circle, from_samples, load_samples
from tests.factories import volksbot


def _circle_samples(n: int, duration: float) -> tuple[np.ndarray, ...]:
    """The paper's circle (radius 1 m, 0.2 m/s) and a heading turning at 0.3 rad/s."""
    t = np.linspace(0.0, duration, n)
    a = 0.2 * t
    return t, np.cos(a), np.sin(a), 0.3 * t


def test_every_existing_name_is_still_importable() -> None:
    for name in ("RefSample", "Reference", "Path", "Heading", "ConstantPoint", "StraightLine",
                 "Circle", "Lemniscate", "ConstantHeading", "HeadingRate",
                 "PathHeadingReference", "constant_pose", "straight_line", "circle",
                 "lemniscate", "FeasibilityReport", "check_feasibility"):
        assert getattr(references, name) is not None
    from qpguide.references.analytic import Circle
    assert references.Circle is Circle


def test_the_spline_passes_through_the_samples_and_is_scipys() -> None:
    t, x, y, phi = _circle_samples(40, 10.0)
    ref = from_samples(t, x, y, phi)
    for k in range(t.size):
        s = ref(float(t[k]))
        assert s.r == pytest.approx((x[k], y[k]), abs=1e-14)
        assert s.phi == pytest.approx(phi[k], abs=1e-14)
    spline = CubicSpline(t, np.column_stack([x, y, phi]), bc_type="not-a-knot")
    for tq in np.linspace(0.0, 10.0, 97):
        s = ref(float(tq))
        v = spline(tq, 1)
        assert s.rdot == pytest.approx(tuple(v[:2]), abs=1e-12)
        assert s.phidot == pytest.approx(v[2], abs=1e-12)
        (ax, ay), aphi = ref.acceleration(float(tq))
        assert (ax, ay, aphi) == pytest.approx(tuple(spline(tq, 2)), abs=1e-11)


def test_a_densely_sampled_circle_is_the_circle() -> None:
    """Cubic interpolation: position error O(h^4), velocity O(h^3)."""
    t, x, y, phi = _circle_samples(201, 20.0)
    ref = from_samples(t, x, y, phi)
    exact = circle(1.0, 0.2)
    ts = np.linspace(0.0, 20.0, 1001)
    r, rdot, p, w = ref.samples(ts)
    for k, tq in enumerate(ts):
        e = exact(float(tq))
        assert np.hypot(*(r[k] - e.r)) < 1e-7
        assert np.hypot(*(rdot[k] - e.rdot)) < 1e-6
    assert np.allclose(w, 0.3, atol=1e-9) and np.allclose(p, 0.3 * ts, atol=1e-9)


def test_the_vectorised_samples_equal_the_calls() -> None:
    t, x, y, phi = _circle_samples(30, 6.0)
    ref = from_samples(t, x, y, phi, hold_last=True)
    ts = np.array([0.0, 0.37, 2.0, 5.999, 6.0, 7.5])
    r, rdot, p, w = ref.samples(ts)
    for k, tq in enumerate(ts):
        s = ref(float(tq))
        assert np.allclose(s.r, r[k], atol=1e-14) and np.allclose(s.rdot, rdot[k], atol=1e-13)
        assert s.phi == pytest.approx(p[k], abs=1e-14) and s.phidot == pytest.approx(w[k],
                                                                                      abs=1e-13)


def test_the_heading_is_unwrapped_before_the_fit() -> None:
    t = np.linspace(0.0, 3.0, 7)
    true = 0.5 + 2.0 * t  # turns through 6 rad: wrapped samples jump by 2 pi
    wrapped = np.angle(np.exp(1j * true))
    ref = from_samples(t, np.zeros(7), np.zeros(7), wrapped)
    assert ref(1.7).phidot == pytest.approx(2.0, abs=1e-12)
    assert ref(3.0).phi == pytest.approx(true[-1], abs=1e-12)


def test_hold_last_clamps_the_end_and_holds_the_pose() -> None:
    t, x, y, phi = _circle_samples(12, 5.0)
    ref = from_samples(t, x, y, phi, hold_last=True)
    end = ref(5.0)
    assert end.rdot == pytest.approx((0.0, 0.0), abs=1e-15) and end.phidot == pytest.approx(
        0.0, abs=1e-15)
    after = ref(9.0)
    assert after.r == (x[-1], y[-1]) and after.phi == phi[-1]
    assert after.rdot == (0.0, 0.0) and after.phidot == 0.0
    assert ref.acceleration(9.0) == ((0.0, 0.0), 0.0)
    # velocity continuous across the end: just before it, it tends to zero
    assert math.hypot(*ref(5.0 - 1e-6).rdot) < 1e-5
    assert ref.duration == 5.0


def test_a_query_past_the_end_without_hold_is_refused() -> None:
    t, x, y, phi = _circle_samples(12, 5.0)
    ref = from_samples(t, x, y, phi)
    ref(5.0 + 1e-12)  # the rounding of k dt reads the last sample
    with pytest.raises(InvalidInputError, match=r"samples: queried at t = 5\.5 s, past the "
                       r"last sample at t = 5 s.*hold_last=True"):
        ref(5.5)
    with pytest.raises(InvalidInputError, match="hold_last"):
        ref.samples([1.0, 6.0])


@pytest.mark.parametrize(("columns", "message"), [
    ((np.array([0.0, 1.0, 1.0, 2.0]), None), r"samples: row 2: t = 1 s repeats .*row 1.*"
     r"increase strictly"),
    ((np.array([0.0, 2.0, 1.0, 3.0]), None), r"samples: row 2: t = 1 s goes back"),
    ((np.array([0.5, 1.0, 2.0, 3.0]), None), r"samples: row 0: the first time is t = 0\.5 s"
     r".*shift"),
    ((np.array([0.0, 1.0, math.nan, 3.0]), None), r"samples: row 2: t = nan is not finite"),
    ((np.array([0.0, 1.0, 2.0]), None), r"3 sample\(s\); the cubic spline needs at least 4"),
    ((np.array([0.0, 1.0, 2.0, 3.0]), np.zeros(5)), r"different lengths t 4, x 5"),
    ((np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, math.inf, 0.0, 0.0])),
     r"row 1: x = inf is not finite"),
])
def test_bad_samples_are_refused_with_the_row_and_the_fix(columns: tuple, message: str) -> None:
    t, x = columns
    n = t.size
    x = np.zeros(n) if x is None else x
    with pytest.raises(InvalidInputError, match=message):
        from_samples(t, x, np.zeros(n), np.zeros(n))


def test_csv_and_npz_files_round_trip(tmp_path) -> None:
    t, x, y, phi = _circle_samples(20, 4.0)
    csv = tmp_path / "path.csv"
    csv.write_text("t, x, y, phi\n" + "\n".join(
        f"{a!r},{b!r},{c!r},{d!r}" for a, b, c, d in zip(t.tolist(), x.tolist(), y.tolist(),
                                                         phi.tolist(), strict=True)) + "\n")
    npz = tmp_path / "path.npz"
    np.savez(npz, t=t, x=x, y=y, phi=phi)
    direct = from_samples(t, x, y, phi, hold_last=True)
    for path in (csv, npz):
        ref = load_samples(path, hold_last=True)
        assert ref.source == str(path)
        for tq in (0.0, 1.234, 4.0, 6.0):
            assert ref(tq) == direct(tq)


def test_bad_files_name_the_file_the_line_and_the_fix(tmp_path) -> None:
    bad_header = tmp_path / "a.csv"
    bad_header.write_text("time,x,y,theta\n0,0,0,0\n")
    with pytest.raises(InvalidInputError, match=r"a\.csv: line 1: .*must be t,x,y,phi"):
        load_samples(bad_header)
    bad_line = tmp_path / "b.csv"
    bad_line.write_text("t,x,y,phi\n0,0,0,0\n1,0,zero,0\n")
    with pytest.raises(InvalidInputError, match=r"b\.csv: row 1: line 3 is '1,0,zero,0'"):
        load_samples(bad_line)
    repeated = tmp_path / "c.csv"
    repeated.write_text("t,x,y,phi\n0,0,0,0\n1,0,0,0\n1,1,0,0\n2,0,0,0\n")
    with pytest.raises(InvalidInputError, match=r"c\.csv: row 2: t = 1 s repeats"):
        load_samples(repeated)
    missing = tmp_path / "d.npz"
    np.savez(missing, t=np.arange(5.0), x=np.zeros(5), y=np.zeros(5))
    with pytest.raises(InvalidInputError, match=r"d\.npz: no array\(s\) phi"):
        load_samples(missing)
    with pytest.raises(InvalidInputError, match=r"e\.txt: unknown extension"):
        load_samples(tmp_path / "e.txt")


def test_feasibility_on_samples_matches_the_analytic_circle() -> None:
    robot = volksbot()
    t, x, y, _ = _circle_samples(301, 30.0)
    sampled = from_samples(t, x, y, np.zeros(t.size))
    a = check_feasibility(robot, circle(1.0, 0.2), 30.0)
    b = check_feasibility(robot, sampled, 30.0)
    assert b.position_load == pytest.approx(a.position_load, rel=1e-6)
    assert b.feasible and b.position_intervals == () and b.heading_intervals == ()


def test_feasibility_names_the_intervals_that_break() -> None:
    """A straight path that speeds up to 0.5 m/s over [2, 4] s and slows down after."""
    robot = volksbot()
    t = np.linspace(0.0, 6.0, 601)
    v = np.where((t > 2.0) & (t < 4.0), 0.5, 0.05)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    ref = from_samples(t, x, np.zeros(t.size), np.zeros(t.size))
    f = check_feasibility(robot, ref, 6.0)
    row = float(np.max(np.hypot(robot.Jl[:, 0], robot.Jl[:, 1]) / robot.qdot_max))
    assert not f.feasible and f.position_load > 0.5
    (start, end), = f.position_intervals
    speed = np.hypot(*ref.samples(np.arange(0.0, 6.005, 0.01))[1].T)
    bad = np.arange(0.0, 6.005, 0.01)[speed * row >= 0.5]
    assert (start, end) == (pytest.approx(bad[0]), pytest.approx(bad[-1]))
    assert 1.9 < start < 2.1 and 3.9 < end < 4.1
    assert "eq. (36) fails over t in [" in f.describe()


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(0.01, 1.0), min_size=4, max_size=12),
       st.lists(st.floats(-2.0, 2.0), min_size=12, max_size=12))
def test_the_reference_is_c1_inside_the_samples(steps: list[float], values: list[float]) -> None:
    """Velocity from the reference equals the central difference of its positions."""
    t = np.concatenate([[0.0], np.cumsum(steps)])
    n = t.size
    v = np.array(values[:n] + [0.0] * (n - len(values[:n])))
    ref = from_samples(t, v, v[::-1], 0.1 * v)
    h = 1e-6
    for tq in np.linspace(h, t[-1] - h, 13):
        a, b = ref(float(tq - h)), ref(float(tq + h))
        s = ref(float(tq))
        fd = ((b.r[0] - a.r[0]) / (2 * h), (b.r[1] - a.r[1]) / (2 * h))
        assert s.rdot == pytest.approx(fd, rel=1e-6, abs=1e-5)


def test_a_sampled_reference_runs_in_simulate() -> None:
    robot = volksbot()
    t, x, y, phi = _circle_samples(101, 10.0)
    ref = from_samples(t, x, y, 0.0 * phi, hold_last=True)
    law = make_controller("sigma", robot, priority="position")
    res = simulate(robot, law, ref, (1.0, 0.0, 0.0), 12.0, 0.01)
    assert res.e_r[-1] < 1e-3 and np.all(res.ref_rdot[-100:] == 0.0)


@pytest.mark.parametrize("rate", [10.0, 100.0])
@pytest.mark.parametrize("priority", ["position", "heading"])
def test_the_paper_circle_sampled_tracks_like_the_analytic_one(rate: float,
                                                               priority: str) -> None:
    """The paper's run (sigma, saturating start, 30 s) on the circle sampled at 10 and
    100 Hz: settling times within 0.05 s and IAEs within 1 % of the analytic circle's."""
    robot = volksbot()
    t = np.arange(0.0, 30.0 + 0.5 / rate, 1.0 / rate)
    a = 0.2 * t  # radius 1 m, 0.2 m/s, constant heading 0
    sampled = from_samples(t, np.cos(a), np.sin(a), 0.0 * t, source=f"circle at {rate:g} Hz")
    pose0 = (-1.0, -1.0, math.pi / 2)
    metrics = []
    for ref in (circle(1.0, 0.2), sampled):
        law = make_controller("sigma", robot, priority=priority, kr=2.0, kphi=2.0)
        metrics.append(compute_metrics(simulate(robot, law, ref, pose0, 30.0, 0.01)))
    exact, got = metrics
    assert math.isfinite(exact.settle_position) and math.isfinite(exact.settle_heading)
    assert abs(got.settle_position - exact.settle_position) <= 0.05
    assert abs(got.settle_heading - exact.settle_heading) <= 0.05
    assert got.iae_position == pytest.approx(exact.iae_position, rel=0.01)
    assert got.iae_heading == pytest.approx(exact.iae_heading, rel=0.01)


def test_feasibility_over_the_samples_own_duration() -> None:
    """``check_feasibility(robot, ref, ref.duration)`` with a duration that is no whole
    number of steps queries no instant past the last sample."""
    t, x, y, phi = _circle_samples(13, 1.236)
    ref = from_samples(t, x, y, phi)
    report = check_feasibility(volksbot(), ref, ref.duration)
    assert report.feasible
