"""``"lexqp"`` with ``decoupled=True``: each level moves only its own task's part of the twist.

The level problems (``qpguide/guidance/lexqp/controller.py``, "Decoupled";
``docs/method.md`` section 7), with ``Jn = [Jl | Ja]`` the normalised wheel
Jacobian, position priority::

    level 1:  t* = argmin |t - R' v_d|^2   s.t.  |Jl t|_j <= 1             (w held at 0)
    level 2:  w* = argmin (w - w_d)^2     s.t.  |Jl t* + Ja w|_j <= 1

and heading priority the other way round (level 1 with the translation held at 0).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, minimize

import qpguide
from qpguide import RefSample, compute_metrics, make_controller, simulate
from qpguide.errors import OptionError
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.tasks import task_terms
from tests.factories import MODELS, PAPER_POSE0, paper_reference, poses, references, robots

PRIORITIES = ["position", "heading"]
MODEL_FILES = ["volksbot", "volksbot_offset", "robotino", "omni4", "youbot", "omni6"]
_ROBOTS = {name: qpguide.load_robot(MODELS / f"{name}.toml") for name in MODEL_FILES}
gains = st.floats(0.2, 5.0)

POSITION_ONLY = (-1.0, -1.0, 0.0)
"""studies/paper_fig4.toml, start 'position_only': only the position is disturbed."""

TOL = 1e-9
"""Agreement with the independent solutions: the levels are solved in closed form, so
only rounding separates them (the vertex enumeration itself is exact to ~1e-12)."""


def model(name: str) -> Robot:
    return _ROBOTS[name]


def desired_twist(pose: tuple[float, float, float], s: RefSample, kr: float,
                  kphi: float) -> np.ndarray:
    """Body-frame ``[R' (rdot_d + Kr e_r), phidot_d + Kphi e_phi]`` from :mod:`qpguide.tasks`."""
    terms = task_terms(*pose, *s.r, *s.rdot, s.phi, s.phidot, kr, 0.0, kr, kphi)
    return np.array([terms[5] + terms[7], terms[6] + terms[8], terms[9] + terms[10]])


def parts(priority: str) -> tuple[list[int], list[int]]:
    """(I1, I2): the twist components of the high- and the low-priority task."""
    return ([0, 1], [2]) if priority == "position" else ([2], [0, 1])


def twist_of(robot: Robot, qdot: np.ndarray) -> np.ndarray:
    return robot.J_pinv @ qdot


# --- independent solutions of the level problems -----------------------------------------


def interval(a: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, float]:
    """``{z : lo <= a z <= hi}`` by two linear programs (HiGHS)."""
    A = np.concatenate([a, -a])[:, None]
    b = np.concatenate([hi, -lo])
    ends = []
    for c in (1.0, -1.0):
        r = linprog([c], A_ub=A, b_ub=b, bounds=[(None, None)], method="highs")
        assert r.status == 0
        ends.append(float(r.x[0]))
    return ends[0], ends[1]


def polygon_vertices(A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Vertices of ``{v : lo <= A v <= hi}`` (2-D), from every pair of its lines."""
    lines = [(A[j], b) for j in range(A.shape[0]) for b in (lo[j], hi[j])]
    verts = []
    for (a1, b1), (a2, b2) in itertools.combinations(lines, 2):
        M = np.array([a1, a2])
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        v = np.linalg.solve(M, [b1, b2])
        if np.all(A @ v >= lo - 1e-10) and np.all(A @ v <= hi + 1e-10):
            verts.append(v)
    return np.array(verts)


def distance_to_polygon(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, p: np.ndarray) -> float:
    """Distance of ``p`` to the polygon: 0 inside, else to the nearest segment between two
    vertices (every edge is such a segment, and no such segment is closer than the polygon)."""
    if np.all(A @ p >= lo) and np.all(A @ p <= hi):
        return 0.0
    verts = polygon_vertices(A, lo, hi)
    if len(verts) == 1:
        return float(np.linalg.norm(p - verts[0]))
    best = math.inf
    for a, b in itertools.combinations(verts, 2):
        ab = b - a
        s = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-300), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + s * ab))))
    return best


def level_error(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, target: np.ndarray) -> float:
    """``min |z - target|  s.t.  lo <= A z <= hi``, by enumeration (independent of qpguide)."""
    if A.shape[1] == 1:
        zl, zh = interval(A[:, 0], lo, hi)
        return float(max(zl - target[0], target[0] - zh, 0.0))
    return distance_to_polygon(A, lo, hi, target)


def slsqp_argmin(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, target: np.ndarray
                 ) -> np.ndarray:
    """The same minimiser by SLSQP with the linear inequality constraints."""
    cons = [{"type": "ineq", "fun": lambda z: hi - A @ z, "jac": lambda z: -A},
            {"type": "ineq", "fun": lambda z: A @ z - lo, "jac": lambda z: A}]
    r = minimize(lambda z: float(np.sum((z - target) ** 2)), np.zeros(A.shape[1]),
                 jac=lambda z: 2.0 * (z - target), constraints=cons, method="SLSQP",
                 options={"ftol": 1e-16, "maxiter": 1000})
    return np.asarray(r.x, dtype=float)


def independent_levels(robot: Robot, d: np.ndarray, priority: str
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``(t1*, z*)`` by SLSQP, each level with the other part held (level 1: at 0)."""
    Jn = robot.J / robot.qdot_max[:, None]
    I1, I2 = parts(priority)
    one = np.ones(robot.n_wheels)
    t1 = slsqp_argmin(Jn[:, I1], -one, one, d[I1])
    shift = Jn[:, I1] @ t1
    z = slsqp_argmin(Jn[:, I2], -one - shift, one - shift, d[I2])
    return t1, z


# --- undisturbed tasks stay undisturbed -------------------------------------------------


@pytest.mark.parametrize("priority", PRIORITIES)
def test_an_undisturbed_heading_stays_at_zero_error(priority: str) -> None:
    """studies/paper_fig4.toml, 'position_only', kinematic: the heading never moves."""
    robot = model("volksbot")
    law = make_controller("lexqp", robot, priority=priority, decoupled=True)
    res = simulate(robot, law, paper_reference(), POSITION_ONLY, 30.0, 0.01)
    assert np.abs(res.e_phi).max() < 1e-9
    assert res.saturated.any()  # not vacuous: the wheels saturate at the start
    assert compute_metrics(res).settle_position < 30.0


def test_coupled_lexqp_spends_the_yaw_rate_there() -> None:
    """Guards the previous test: without ``decoupled`` the heading error grows to 1.58 rad."""
    robot = model("volksbot")
    law = make_controller("lexqp", robot, priority="position")
    res = simulate(robot, law, paper_reference(), POSITION_ONLY, 30.0, 0.01)
    assert np.abs(res.e_phi).max() > 1.0


@pytest.mark.parametrize("heading_off", [math.pi / 2, -2.5, 1.2])
def test_an_undisturbed_position_task_is_met_exactly_under_position_priority(
        heading_off: float) -> None:
    """Start on the circle with the heading off: every command realises the position task's
    desired body velocity ``R(phi)' (rdot_d + Kr e_r)`` exactly, while the yaw rate saturates.

    ``e_r`` itself is not zero, for any law: the kinematic plant holds the body twist over
    the step while the body turns, so the inertial velocity turns with it (an error of
    order ``|v| w dt^2`` per step), and the zero-order hold on the circle alone leaves
    ``1e-4`` m. It is what ``exact`` (which also leaves the translation alone here)
    gives, to rounding. Under heading priority the position task is the lower one: a
    saturated step leaves it only what the yaw rate does not use, as for ``sigma`` and
    ``exact``, so there is nothing to keep.
    """
    robot = model("volksbot")
    ref = paper_reference()
    s = ref(0.0)
    pose0 = (s.r[0], s.r[1], s.phi + heading_off)
    law = make_controller("lexqp", robot, priority="position", decoupled=True)
    res = simulate(robot, law, ref, pose0, 30.0, 0.01)
    assert res.saturated.sum() > 10
    worst = 0.0
    for t, pose, q in zip(res.t, res.pose, res.qdot_cmd, strict=False):
        d = desired_twist(tuple(pose), ref(float(t)), 2.0, 2.0)
        worst = max(worst, float(np.linalg.norm(twist_of(robot, q)[:2] - d[:2])))
    assert worst < 1e-9
    ex = simulate(robot, make_controller("exact", robot), ref, pose0, 30.0, 0.01)
    np.testing.assert_allclose(res.e_r, ex.e_r, rtol=0.0, atol=1e-9)
    assert abs(res.e_phi[-1]) < 1e-3


# --- the bound, and the definition ---------------------------------------------------------


@settings(max_examples=120, deadline=None)
@given(st.sampled_from(MODEL_FILES), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(PRIORITIES))
def test_every_command_respects_the_wheel_bound(
        name: str, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    robot = model(name)
    law = make_controller("lexqp", robot, priority=priority, kr=kr, kphi=kphi, decoupled=True)
    q = law.command(t, pose, ref)
    assert np.all(np.abs(q) <= robot.qdot_max * (1 + 1e-12))
    np.testing.assert_allclose(robot.J @ twist_of(robot, q), q,
                               atol=1e-9 * robot.qdot_max.max())  # a rigid-body twist
    assert law.fallbacks == 0
    for w in law.weights:
        assert math.isnan(w) or 0.0 <= w <= 1.0


@settings(max_examples=120, deadline=None)
@given(st.one_of(st.sampled_from(MODEL_FILES).map(model), robots()), poses(), references(),
       st.floats(0, 20), gains, gains, st.sampled_from(PRIORITIES))
def test_high_priority_level_is_never_worse_than_exact(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    """``exact``'s high-priority velocity, the lower task at zero, is admissible for level 1."""
    kw: dict[str, Any] = {"priority": priority, "kr": kr, "kphi": kphi}
    d = desired_twist(pose, ref(t), kr, kphi)
    I1, _ = parts(priority)
    dec = twist_of(robot, make_controller("lexqp", robot, decoupled=True, **kw)
                   .command(t, pose, ref))
    ex = twist_of(robot, make_controller("exact", robot, **kw).command(t, pose, ref))
    e_dec = float(np.linalg.norm(dec[I1] - d[I1]))
    e_ex = float(np.linalg.norm(ex[I1] - d[I1]))
    assert e_dec <= e_ex + 1e-9 * max(1.0, float(np.linalg.norm(d[I1])))


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(MODEL_FILES), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(PRIORITIES))
def test_levels_match_independent_solutions(
        name: str, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    """Each level's error equals the minimum found by enumeration (vertices and edges of the
    polygon, or the interval by linear programming), the lower one given the higher one's
    choice; and the twist agrees with SLSQP's minimisers of the same two problems."""
    robot = model(name)
    d = desired_twist(pose, ref(t), kr, kphi)
    law = make_controller("lexqp", robot, priority=priority, kr=kr, kphi=kphi, decoupled=True)
    xi = twist_of(robot, law.command(t, pose, ref))
    Jn = robot.J / robot.qdot_max[:, None]
    I1, I2 = parts(priority)
    one = np.ones(robot.n_wheels)
    scale = max(1.0, float(np.abs(d).max()))
    best1 = level_error(Jn[:, I1], -one, one, d[I1])
    assert float(np.linalg.norm(xi[I1] - d[I1])) == pytest.approx(best1, abs=TOL * scale)
    shift = Jn[:, I1] @ xi[I1]  # level 2 given the level-1 part the law chose
    best2 = level_error(Jn[:, I2], -one - shift, one - shift, d[I2])
    assert float(np.linalg.norm(xi[I2] - d[I2])) == pytest.approx(best2, abs=TOL * scale)
    # The minimisers themselves (unique: strictly convex objectives), against SLSQP.
    t1, z = independent_levels(robot, d, priority)
    np.testing.assert_allclose(xi[I1], t1, atol=1e-6 * scale)
    np.testing.assert_allclose(xi[I2], z, atol=1e-5 * scale)


def test_an_admissible_twist_whose_translation_alone_is_not_is_saturated() -> None:
    """Volksbot, position priority: ``Jl v_d = (1.2, -0.6, -0.6)`` exceeds the bound without
    the yaw rate, and ``Ja w_d = -0.2`` on every wheel brings it back. The unsaturated twist
    is admissible (coupled ``lexqp`` returns it), but level 1 holds ``w = 0`` and so scales
    the translation onto the bound, as ``exact`` does; level 2 then meets ``w_d``."""
    robot = model("volksbot")
    Jn = robot.J / robot.qdot_max[:, None]
    v = np.linalg.lstsq(Jn[:, :2], [1.2, -0.6, -0.6], rcond=None)[0]
    w = -0.2 / Jn[0, 2]
    ref = qpguide.references.constant_pose((v[0] / 2.0, v[1] / 2.0), w / 2.0)  # Kr = Kphi = 2
    pose = (0.0, 0.0, 0.0)
    d = desired_twist(pose, ref(0.0), 2.0, 2.0)
    np.testing.assert_allclose(d, [v[0], v[1], w], atol=1e-12)
    coupled = make_controller("lexqp", robot)
    q_c = coupled.command(0.0, pose, ref)
    assert not coupled.saturated
    np.testing.assert_allclose(q_c, robot.J @ d, rtol=1e-12)
    dec = make_controller("lexqp", robot, decoupled=True)
    xi = twist_of(robot, dec.command(0.0, pose, ref))
    assert dec.saturated
    one = np.ones(3)
    assert np.linalg.norm(xi[:2] - d[:2]) == pytest.approx(
        level_error(Jn[:, :2], -one, one, d[:2]), abs=TOL)
    assert np.linalg.norm(xi[:2] - d[:2]) > 0.05
    assert xi[2] == pytest.approx(w, abs=1e-12)
    ex = twist_of(robot, make_controller("exact", robot).command(0.0, pose, ref))
    assert np.linalg.norm(xi[:2] - d[:2]) <= np.linalg.norm(ex[:2] - d[:2]) + TOL


def test_unsaturated_states_return_the_unsaturated_command() -> None:
    robot = model("volksbot")
    ref = paper_reference()
    s = ref(1.0)
    pose = (s.r[0] + 0.003, s.r[1] - 0.002, s.phi + 0.004)
    q_u = make_controller("unsaturated", robot).command(1.0, pose, ref)
    for priority in PRIORITIES:
        law = make_controller("lexqp", robot, priority=priority, decoupled=True)
        np.testing.assert_array_equal(law.command(1.0, pose, ref), q_u)
        assert not law.saturated and law.weights[0] == 1.0


# --- with the rate limits, and the option ------------------------------------------------


@pytest.mark.parametrize("priority", PRIORITIES)
@pytest.mark.parametrize("limits", [{"a_max": 40.0}, {"traction": True},
                                    {"a_max": "traction", "traction": True}])
def test_rate_limits_hold_and_the_heading_stays_undisturbed(
        priority: str, limits: dict[str, Any]) -> None:
    """With ``a_max``/``traction`` the held part is the previous command's: from rest and
    with the heading on its reference that is 0, so the heading still never moves."""
    robot = model("volksbot")
    dt = 0.01
    law = make_controller("lexqp", robot, priority=priority, decoupled=True, **limits)
    res = simulate(robot, law, paper_reference(), POSITION_ONLY, 10.0, dt)
    assert np.all(np.abs(res.qdot_cmd) <= robot.qdot_max)
    assert np.abs(res.e_phi).max() < 1e-9
    if limits.get("a_max") == 40.0:
        steps = np.abs(np.diff(np.vstack([np.zeros(3), res.qdot_cmd]), axis=0))
        assert steps.max() <= 40.0 * dt * (1 + 1e-12)
    assert compute_metrics(res).fallbacks == 0


def test_paper_start_high_priority_first_and_bound_used() -> None:
    robot = model("volksbot")
    for priority in PRIORITIES:
        law = make_controller("lexqp", robot, priority=priority, decoupled=True)
        m = compute_metrics(simulate(robot, law, paper_reference(), PAPER_POSE0, 30.0, 0.01))
        assert m.first == priority
        assert m.max_bound_ratio <= 1.0
        assert m.bound_use_saturated == pytest.approx(1.0, abs=1e-9)


def test_the_option_is_validated_and_described() -> None:
    robot = model("youbot")
    for bad in ("yes", 1, None):
        with pytest.raises(OptionError, match="decoupled"):
            make_controller("lexqp", robot, decoupled=bad)
    for given_ in (False, True):
        law = make_controller("lexqp", robot, priority="heading", decoupled=given_,
                              a_max=30.0)
        d = law.describe()
        assert d["decoupled"] is given_
        args = dict(d)
        assert make_controller(args.pop("name"), robot, **args).describe() == d
    assert make_controller("lexqp", robot).describe()["decoupled"] is False
