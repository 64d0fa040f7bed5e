"""The fast paths of the LTV MPC give the answers of the slow ones.

The banded KKT solve, the vectorised reference preview and linearisation are
checked against independent computations: the MPC's plans against the same QP
solved densely by DAQP's active-set method (an exact method of its own), the
banded LU against SuperLU, the preview against one reference call per time,
the linearisation against the plant's step. No golden numbers.
"""

from __future__ import annotations

import math

import daqp
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import qpguide
from qpguide.guidance.mpc import MPCGuidance
from qpguide.guidance.mpc.discretisation import linearise, pose_step_jacobians, rollout
from qpguide.guidance.mpc.ltv import LTVSolver, active_set
from qpguide.references import RefSample, circle, constant_pose, lemniscate, straight_line
from qpguide.robot.kinematics import integrate_pose
from tests.factories import MODELS, PAPER_POSE0, paper_reference, volksbot


def dense_optimum(qp: object) -> np.ndarray:
    """The QP solved densely by DAQP (equality rows flagged), independently of the MPC."""
    P, q, A, lo, hi = qp.P, qp.q, qp.A, qp.l, qp.u  # type: ignore[attr-defined]
    Pf = (P + sp.triu(P, 1).T).toarray()
    sense = np.where(lo == hi, 5, 0).astype(np.intc)
    x, _, flag, _ = daqp.solve(Pf, q, A.toarray(), np.minimum(hi, 1e30), np.maximum(lo, -1e30),
                               sense)
    assert flag in (1, 2)
    return np.asarray(x, dtype=float)


@pytest.mark.parametrize("robot_file, pose0, opts", [
    ("volksbot.toml", PAPER_POSE0, {}),
    ("volksbot.toml", PAPER_POSE0, {"priority": "heading", "horizon": 5}),
    ("volksbot.toml", PAPER_POSE0, {"a_max": 20.0, "horizon": 12}),
    # (On the paper's circle the 4-wheel robot's saturated active sets are degenerate: their
    # KKT systems are singular, OSQP answers those steps, as before.)
    ("omni4.toml", (0.5, -0.5, 1.0), {"horizon": 8}),
])
def test_plans_are_the_optimum_of_their_qp_on_a_closed_loop(
        robot_file: str, pose0: tuple[float, float, float], opts: dict[str, object]) -> None:
    """Every 5th step of a closed loop (saturated, then not): the plan's first twist is the
    QP's optimum as DAQP finds it, to 1e-6 rad/s in wheel speed (OSQP's eps 1e-6 answers of
    this QP are off by up to 0.1 rad/s), on every step the active-set path answered (all but
    a few)."""
    robot = qpguide.load_robot(MODELS / robot_file)
    law = MPCGuidance(robot, period=0.01, **opts)  # type: ignore[arg-type]
    law.start_run(0.01)
    ref = (paper_reference() if robot_file == "volksbot.toml"
           else lemniscate(size=1.0, frequency=0.3, heading_rate=0.2))
    x = pose0
    H = law.horizon
    backend = law.backend
    assert isinstance(backend, LTVSolver)
    worst = 0.0
    exact_steps = checked = 0
    for k in range(150):
        before = backend.shortcuts + backend.refined
        q = law.command(0.01 * k, x, ref)
        if k % 5 == 0 and backend.shortcuts + backend.refined > before:
            assert law.last_plan is not None
            z = dense_optimum(backend.last_qp())
            u_dense = z[3 * H:3 * H + 3]
            worst = max(worst, float(np.max(np.abs(robot.J @ (law.last_plan.twists[0]
                                                              - u_dense)))))
            exact_steps += 1
        checked += k % 5 == 0
        vx, vy, w = (float(v) for v in robot.J_pinv @ q)
        x = integrate_pose(x[0], x[1], x[2], vx, vy, w, 0.01)
    assert exact_steps >= 0.9 * checked
    assert worst < 1e-6


@pytest.mark.parametrize("opts", [{}, {"traction": True}, {"decoupled": True,
                                                            "priority": "heading"}])
def test_banded_kkt_solve_equals_superlu(opts: dict[str, object]) -> None:
    """On random active sets of a real KKT system, with the inactive rows left out of the
    band or not."""
    robot = volksbot()
    law = MPCGuidance(robot, horizon=9, period=0.01, **opts)  # type: ignore[arg-type]
    law.start_run(0.01)
    ref = paper_reference()
    law.command(0.0, PAPER_POSE0, ref)
    backend = law.backend
    assert isinstance(backend, LTVSolver)
    pat = backend.patterns
    Pv = backend.last_qp().P.data
    rng = np.random.default_rng(3)
    m = pat.A_pattern.shape[0]
    for _ in range(10):
        act = np.zeros(m, dtype=bool)
        act[:pat.n_eq] = True
        act[pat.n_eq:] = rng.random(m - pat.n_eq) < 0.15
        values = pat.kkt_values(Pv, backend._Ax, act.astype(float))
        rhs = rng.normal(size=pat.K_shape[0])
        rhs[pat.problem.n_z:][~act] = 0.0
        K = sp.csc_matrix((values, pat.K_indices, pat.K_indptr), shape=pat.K_shape)
        try:
            ref_sol = spla.splu(K).solve(rhs)
        except RuntimeError:  # a singular set: the band must not claim a solution either
            sol = active_set.kkt_solve(pat, values, rhs, act)
            assert sol is None or np.abs(K @ sol - rhs).max() > 1e-8
            continue
        for active in (act, None):
            sol = active_set.kkt_solve(pat, values, rhs, active)
            assert sol is not None
            scale = 1.0 + np.abs(ref_sol).max()
            assert np.abs(sol - ref_sol).max() <= 1e-7 * scale
            assert np.abs(K @ sol - rhs).max() <= 1e-9 * (1.0 + np.abs(rhs).max())


class Wrapper:
    """A reference wrapper that names what it wraps, as the simulator's recorder does."""

    def __init__(self, reference: object, shift: float = 0.0) -> None:
        self.wrapped = reference
        self.shift = shift
        self.calls: list[float] = []

    def __call__(self, t: float) -> RefSample:
        self.calls.append(t)
        s = self.wrapped(t)  # type: ignore[operator]
        return RefSample((s.r[0] + self.shift, s.r[1]), s.rdot, s.phi, s.phidot)


REFERENCES = [circle(1.0, 0.2), circle(0.5, -0.3, (0.2, 1.0), 0.4, 3.0, -0.7),
              lemniscate(1.2, 0.3, (1.0, 2.0), -3.1, 2.0),
              straight_line((1.0, 2.0), (0.3, -0.1), 3.1, 0.5),
              constant_pose((0.5, 0.2), 3.14159)]


@pytest.mark.parametrize("reference", REFERENCES)
def test_vectorised_preview_equals_one_call_per_time(reference: object) -> None:
    law = MPCGuidance(volksbot(), horizon=17, period=0.01)
    pb = law.problem
    assert pb is not None
    for t, pose in [(0.0, PAPER_POSE0), (12.34, (0.3, 0.1, -3.0)), (100.0, (0.0, 0.0, 7.0))]:
        each = pb.preview(t, pose, lambda s: reference(s))  # type: ignore[operator]
        for ref in (reference, Wrapper(reference), Wrapper(reference, 1e-3)):
            fast = pb.preview(t, pose, ref)  # type: ignore[arg-type]
            shift = getattr(ref, "shift", 0.0)
            for name in ("r", "phi", "twist", "rdot", "phidot"):
                a, b = getattr(fast, name), getattr(each, name)
                if name == "r":
                    b = b + np.array([shift, 0.0])
                if shift and name == "twist":
                    continue  # the shifted reference's own plan
                np.testing.assert_array_equal(a, b, err_msg=name)
            if isinstance(ref, Wrapper):
                assert ref.calls[0] == t  # the recorder's sample is taken


def test_linearisation_equals_the_plant_step_and_its_jacobians() -> None:
    rng = np.random.default_rng(5)
    for H in (1, 5, 40):
        h = np.full(H, 0.1)
        h[0] = 0.01
        u = rng.normal(size=(H, 3))
        u[::2, 2] *= 1e-6  # both branches of the small-angle series
        pose = (0.3, -1.0, 2.0)
        lin = linearise(pose, u, h)
        poses = rollout(pose, u, h)
        np.testing.assert_allclose(lin.poses, poses, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(lin.poses[:, 2], poses[:, 2])
        A, B = pose_step_jacobians(lin.starts, u, h)
        np.testing.assert_array_equal(lin.A, A)
        np.testing.assert_array_equal(lin.B, B)


def test_closed_loop_states_stay_finite_and_the_shortcut_answers() -> None:
    """The banded path answers most steps of the paper run without OSQP."""
    robot = volksbot()
    law = MPCGuidance(robot, horizon=20, period=0.01)
    law.start_run(0.01)
    ref = paper_reference()
    x = PAPER_POSE0
    for k in range(100):
        q = law.command(0.01 * k, x, ref)
        assert all(math.isfinite(v) for v in q.tolist())
        vx, vy, w = (float(v) for v in robot.J_pinv @ q)
        x = integrate_pose(x[0], x[1], x[2], vx, vy, w, 0.01)
    backend = law.backend
    assert isinstance(backend, LTVSolver)
    assert backend.shortcuts >= 90
