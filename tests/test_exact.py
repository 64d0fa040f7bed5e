"""``"exact"``: the ratio test against sequences of QPs and LPs, and against ``sigma``."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from qpguide import RefSample, compute_metrics, make_controller, simulate
from qpguide.analysis.gap import explain_step, largest_gap
from qpguide.guidance.exact import exact_weights
from qpguide.references import Reference
from qpguide.robot.kinematics import rotation
from qpguide.robot.model import Robot
from qpguide.saturation import IDLE_TASK, saturation_weights
from qpguide.tasks import wrap_angle
from tests.factories import PAPER_POSE0, paper_reference, poses, references, robots, volksbot


def report_weights(factors: Sequence[float], norms: Sequence[float],
                   threshold: float = IDLE_TASK) -> tuple[float, ...]:
    """The reported weights: the law's ``factors``, 0 for a task whose norm (in units of
    the wheel limit) is below ``threshold``."""
    return tuple(f if x >= threshold else 0.0 for f, x in zip(factors, norms, strict=True))


PRIORITIES = ["position", "heading"]
gains = st.floats(0.2, 5.0)


def normalised_tasks(robot: Robot, pose: tuple[float, float, float], s: RefSample, kr: float,
                     kphi: float, priority: str) -> np.ndarray:
    """Eqs. (38)-(41) / (47)-(50) in numpy, each wheel in units of its limit (4, N)."""
    Rt = rotation(pose[2]).T
    e_r = np.array(s.r) - np.array(pose[:2])
    pos = [robot.Jl @ Rt @ np.array(s.rdot), robot.Jl @ Rt @ (kr * e_r)]
    head = [robot.Ja * s.phidot, robot.Ja * kphi * wrap_angle(s.phi - pose[2])]
    return np.array(pos + head if priority == "position" else head + pos) / robot.qdot_max


def sequential_qps(tasks: np.ndarray, c1: float = 1.0) -> list[float]:
    """Each weight by OSQP: ``min (alpha - 1)^2  s.t.  |p + alpha v| <= c1, 0 <= alpha <= 1``.

    The largest admissible ``alpha <= 1`` is the projection of 1 onto the admissible
    interval, so this QP solves "maximise alpha_h given the weights above".
    """
    p = np.zeros(tasks.shape[1])
    out = []
    for v in tasks:
        if not np.any(v):
            out.append(0.0)
            continue
        s = osqp.OSQP()
        # Rows scaled to unit coefficients (ADMM's accuracy on one variable otherwise
        # depends on the spread of |v_j|); wheels the task does not load are dropped.
        on = v != 0.0
        scale = np.abs(v[on])
        A = sp.csc_matrix(np.concatenate([v[on] / scale, [1.0]])[:, None])
        s.setup(sp.csc_matrix([[1.0]]), np.array([-1.0]), A,
                np.concatenate([(-c1 - p[on]) / scale, [0.0]]),
                np.concatenate([(c1 - p[on]) / scale, [1.0]]),
                eps_abs=1e-9, eps_rel=1e-9, max_iter=100000, verbose=False,
                polishing=False, check_dualgap=False, scaling=0, adaptive_rho_interval=25)
        r = s.solve(raise_error=False)
        assert r.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        alpha = float(np.clip(r.x[0], 0.0, 1.0))
        out.append(alpha)
        p = _into_box(p + alpha * v, c1)
    return out


def _into_box(p: np.ndarray, c1: float) -> np.ndarray:
    """Remove what the solver's tolerance (or rounding) left outside ``|p| <= c1``.

    Otherwise a later task whose entry on that wheel is rounding noise (1e-17
    where a wheel has no lever arm) would see the next problem infeasible or, with
    the excess admitted, unconstrained on that wheel.
    """
    return np.clip(p, -c1, c1)


def sequential_lps(tasks: np.ndarray, c1: float = 1.0) -> list[float]:
    """Each weight by HiGHS: ``max alpha  s.t.  |p + alpha v| <= c1, 0 <= alpha <= 1``."""
    p = np.zeros(tasks.shape[1])
    out = []
    for v in tasks:
        if not np.any(v):
            out.append(0.0)
            continue
        res = linprog([-1.0], A_ub=np.concatenate([v, -v])[:, None],
                      b_ub=np.concatenate([c1 - p, c1 + p]), bounds=[(0.0, 1.0)],
                      method="highs")
        assert res.status == 0
        alpha = float(res.x[0])
        out.append(alpha)
        p = _into_box(p + alpha * v, c1)
    return out


@settings(max_examples=150, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(PRIORITIES))
def test_exact_weights_dominate_sigma_and_both_keep_the_bound(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str) -> None:
    kw = {"priority": priority, "kr": kr, "kphi": kphi}
    ex, sig = make_controller("exact", robot, **kw), make_controller("sigma", robot, **kw)
    q_ex, q_sig = ex.command(t, pose, ref), sig.command(t, pose, ref)
    assert np.all(np.array(ex.weights) >= np.array(sig.weights) - 1e-12)
    for q in (q_ex, q_sig):
        assert np.all(np.abs(q) <= robot.qdot_max)
    # exact scales a task only as far as the bound forces: after the first scaled task
    # the most loaded wheel is at its limit (later tasks may then unload it).
    tasks = normalised_tasks(robot, pose, ref(t), kr, kphi, priority)
    w = np.array(ex.weights)
    scaled = [h for h in range(4) if w[h] < 1.0 and np.max(np.abs(tasks[h])) >= IDLE_TASK]
    if scaled:
        partial = w[: scaled[0] + 1] @ tasks[: scaled[0] + 1]
        assert float(np.max(np.abs(partial))) == pytest.approx(1.0, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), gains, gains,
       st.sampled_from(PRIORITIES), st.sampled_from([1.0, 0.7]))
@example(volksbot(), (-1.424, 2.114, -2.5548866058981376e-05), paper_reference(), 9.127, 2.0,
         2.0, "position", 1.0)
def test_exact_agrees_with_a_sequence_of_osqp_qps_and_of_lps(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float, kr: float,
        kphi: float, priority: str, c1: float) -> None:
    # ADMM (OSQP) is accurate on reasonably conditioned data; the models are far inside this.
    assume(np.linalg.cond(robot.J / robot.qdot_max[:, None]) < 100)
    tasks = normalised_tasks(robot, pose, ref(t), kr, kphi, priority)
    c = make_controller("exact", robot, priority=priority, kr=kr, kphi=kphi, c1=c1)
    q = c.command(t, pose, ref)
    # Compare what each weight puts on the wheels, alpha_h ||qdot_h||: a weight of a tiny
    # task is ill-determined (a sliver of 1e-11 left by rounding allows alpha ~ 1e-5).
    norms = np.max(np.abs(tasks), axis=1)
    # The references' feasibility tolerances (HiGHS 1e-7, OSQP 1e-9) cannot resolve a lever
    # far below them: a task entry of 1e-12 on a wheel that sits exactly at its bound (a
    # heading error of 1e-13 rad turns a position task by that much) blocks the task in exact
    # arithmetic, as in `exact`, and not within the references' tolerance. Compare only
    # where every non-zero entry is resolvable.
    entries = np.abs(tasks[norms > 0])
    assume(not np.any((entries > 0) & (entries < 1e-6)))
    # OSQP meets each bound to ~1e-9 of the limit; the next task's ratio test divides that
    # residual by the task's entry on the binding wheel, so the error on alpha_h ||qdot_h||
    # is amplified by up to ||qdot_h|| / min_j |qdot_hj| (a wheel with little lever arm).
    spread = [float(np.max(np.abs(v)) / np.min(np.abs(v[v != 0]))) if np.any(v) else 1.0
              for v in tasks]
    np.testing.assert_allclose(np.array(c.weights) * norms,
                               np.array(sequential_qps(tasks, c1)) * norms,
                               atol=1e-6 * max(1.0, 1e-2 * max(spread)))
    np.testing.assert_allclose(np.array(c.weights) * norms,
                               np.array(sequential_lps(tasks, c1)) * norms, atol=1e-9)
    np.testing.assert_allclose(q, np.array(c.weights) @ (tasks * robot.qdot_max),
                               atol=1e-9 * float(robot.qdot_max.max()))
    # The ratio test on the law's own tasks gives the law's weights to the bit; the tasks
    # agree with the numpy transcription to rounding. (Weights from the transcription's
    # tasks may not: a task held back by a wheel at the bound gets the rounding residue
    # of that wheel divided by its entry, e.g. 3.8e-12 against 0 in the @example.)
    own = c.task_vectors(c.task_terms(t, pose, ref))
    np.testing.assert_allclose(np.array(own), tasks, rtol=1e-12,
                               atol=1e-15 * (1.0 + float(np.abs(tasks).max())))
    assert exact_weights(own, c1)[0] == c.weights


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 8).flatmap(lambda n: st.lists(
    st.lists(st.floats(-5, 5), min_size=n, max_size=n) | st.just([0.0] * n),
    min_size=1, max_size=6)), st.floats(0.1, 1.0))
def test_exact_weights_are_lexicographically_maximal(tasks: list[list[float]],
                                                     c1: float) -> None:
    """No weight can grow without a wheel leaving the bound, given the weights above it;
    and the capacities are the headroom of the most loaded wheel. An idle task (below
    IDLE_TASK of the limit) reports 0, whatever factor the command gives it."""
    w, caps = exact_weights(tasks, c1)
    T = np.array(tasks)
    p = np.zeros(T.shape[1])
    for h, v in enumerate(T):
        assert caps[h] == pytest.approx(c1 - float(np.max(np.abs(p))), abs=1e-12)
        assert caps[h] == 0.0 or caps[h] >= IDLE_TASK
        assert 0.0 <= w[h] <= 1.0
        p = p + w[h] * v
        assert float(np.max(np.abs(p))) <= c1 * (1 + 1e-12)
        if float(np.max(np.abs(v))) < IDLE_TASK:
            assert w[h] == 0.0  # as sigma(0, c) = 0, eq. (31)
        elif w[h] < 1.0:
            grown = p + 1e-9 * v
            assert float(np.max(np.abs(grown))) > c1 * (1 - 1e-12)
    norms = [float(np.max(np.abs(v))) for v in T]
    sw = report_weights(saturation_weights(norms, c1)[0], norms)
    assert all(a >= b - 1e-12 for a, b in zip(w, sw, strict=True))


def test_the_two_ways_eq_34_overbooks() -> None:
    # Norms on different wheels: eq. (34) books 0.5 for task 1, wheel 2 never carries it.
    w, caps = exact_weights([[0.5, 0.0, 0.0], [0.0, 0.8, 0.0]])
    sw, scaps = saturation_weights([0.5, 0.8])
    assert w == (1.0, 1.0) and caps == (1.0, 0.5)
    assert sw == (1.0, pytest.approx(0.625)) and scaps == (1.0, 0.5)
    # Opposite signs on the same wheel: task 2 partly cancels task 1.
    w, _ = exact_weights([[0.6, 0.0], [-1.2, 0.0]])
    assert w == (1.0, 1.0)
    assert saturation_weights([0.6, 1.2])[0][1] == pytest.approx(1 / 3)
    # Same sign, same wheel: the triangle inequality is tight, both laws agree.
    w, _ = exact_weights([[0.6, 0.0], [1.2, 0.0]])
    assert w[1] == pytest.approx(1 / 3) == saturation_weights([0.6, 1.2])[0][1]


def test_exact_respects_a_reduced_bound() -> None:
    robot = volksbot()
    c = make_controller("exact", robot, c1=0.5)
    q = c.command(0.0, PAPER_POSE0, paper_reference())
    assert float(np.max(np.abs(q) / robot.qdot_max)) == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(ValueError, match="c1"):
        make_controller("exact", robot, c1=1.5)


@pytest.mark.parametrize("priority", PRIORITIES)
def test_paper_experiment_with_exact(priority: str) -> None:
    """The paper's claims hold for exact too, and it uses the whole bound while saturated."""
    robot = volksbot()
    c = make_controller("exact", robot, priority=priority)
    m = compute_metrics(simulate(robot, c, paper_reference(), PAPER_POSE0, 30.0, 0.01))
    sig = compute_metrics(simulate(robot, make_controller("sigma", robot, priority=priority),
                                   paper_reference(), PAPER_POSE0, 30.0, 0.01))
    assert m.first == priority
    assert m.final_e_r < 0.01 and m.final_e_phi < 0.01
    assert m.max_bound_ratio <= 1.0
    assert m.bound_use_saturated == pytest.approx(1.0, abs=1e-9)
    assert sig.bound_use_saturated < 0.7  # the paper's law leaves a third of the bound unused
    assert not math.isnan(m.settle_position) and not math.isnan(m.settle_heading)


@settings(max_examples=60, deadline=None)
@given(robots(), poses(), references(), st.floats(0, 20), st.sampled_from(PRIORITIES))
def test_gap_step_accounts_for_the_difference(
        robot: Robot, pose: tuple[float, float, float], ref: Reference, t: float,
        priority: str) -> None:
    g = explain_step(robot, pose, ref(t), priority, t=t)
    tasks = normalised_tasks(robot, pose, ref(t), 2.0, 2.0, priority)
    np.testing.assert_allclose(g.tasks, tasks, atol=1e-9 * (1 + float(np.abs(tasks).max())))
    assert np.all(g.weight_gain >= -1e-12)
    # The triangle inequality: what eq. (34) books bounds what the wheels carry.
    assert np.all(g.sigma_booked_load >= g.sigma_partial_load - 1e-12)
    # After the last task the partial sum is sigma's command (eq. (33)).
    np.testing.assert_allclose(np.abs(g.sigma_partial[-1]), g.sigma_load, atol=1e-9)
    assert g.exact_bound_use <= 1.0 + 1e-12 and g.sigma_bound_use <= 1.0 + 1e-12
    assert g.lexqp_load is not None and float(g.lexqp_load.max()) <= 1.0
    text = g.describe()
    assert ("first gap at" in text) == bool(np.any(g.weight_gain > 1e-9))


def test_largest_gap_of_the_paper_run() -> None:
    robot = volksbot()
    res = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0,
                   30.0, 0.01)
    g = largest_gap(robot, res, paper_reference())
    assert g.exact_bound_use == pytest.approx(1.0, abs=1e-9)
    assert g.sigma_bound_use < 0.25  # eq. (34) books the whole bound, the wheels carry < 1/4
    assert g.sigma_booked_load[-1] == pytest.approx(1.0, abs=1e-9)
    assert "first gap at 'Kr e_r'" in g.describe()
