"""The MPC's exact pose step: CasADi equals the plant, Jacobians, inverse, LTV prediction error."""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from qpguide.guidance.mpc.discretisation import (
    pose_step_casadi,
    pose_step_curvature,
    pose_step_jacobians,
    rollout,
    twist_between,
)
from qpguide.robot.kinematics import integrate_pose


def pose_step(pose: Sequence[float], twist: Sequence[float], h: float
              ) -> tuple[float, float, float]:
    """Pose after ``h`` [s] under the body twist ``twist`` [m/s, m/s, rad/s] (the plant's step)."""
    return integrate_pose(pose[0], pose[1], pose[2], twist[0], twist[1], twist[2], h)


_x = ca.SX.sym("x", 3)
_u = ca.SX.sym("u", 3)
_h = ca.SX.sym("h")
_F = ca.Function("F", [_x, _u, _h], [pose_step_casadi(_x, _u, _h)])
_JF = ca.Function("JF", [_x, _u, _h], [ca.jacobian(pose_step_casadi(_x, _u, _h), _x),
                                       ca.jacobian(pose_step_casadi(_x, _u, _h), _u)])

# Yaw rates that exercise the exact branch, both series branches and their switch points.
yaw_rates = st.one_of(st.floats(-4.0, 4.0), st.sampled_from([0.0, 1e-9, -1e-6, 9.9e-4, 1e-3,
                                                              0.0999, 0.1001, -0.1]))
speeds = st.floats(-1.0, 1.0)
steps = st.sampled_from([0.01, 0.05, 0.1, 0.3])


@settings(max_examples=300, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-7, 7), speeds, speeds, yaw_rates, steps)
def test_casadi_step_equals_the_plant(x: float, y: float, phi: float, vx: float, vy: float,
                                      w: float, h: float) -> None:
    """The CasADi step is the plant's step (same series switch), to rounding."""
    ours = np.array(_F([x, y, phi], [vx, vy, w], h)).ravel()
    plant = np.array(integrate_pose(x, y, phi, vx, vy, w, h))
    assert np.max(np.abs(ours - plant)) <= 4e-15 * (1.0 + np.max(np.abs(plant)))


@settings(max_examples=200, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-7, 7), speeds, speeds, yaw_rates, steps)
def test_jacobians_match_casadi_ad_and_finite_differences(x: float, y: float, phi: float,
                                                          vx: float, vy: float, w: float,
                                                          h: float) -> None:
    pose, twist = np.array([x, y, phi]), np.array([vx, vy, w])
    A, B = pose_step_jacobians(pose[None, :], twist[None, :], h)
    Aad, Bad = (np.array(M) for M in _JF(pose, twist, h))
    # CasADi differentiates the exact branch, whose terms cancel to ~1e-16 / (w h)^2 just
    # above the series switch (|w h| = 1e-4): ~1e-8 relative there; ours uses series up to 1e-2.
    assert np.allclose(A[0], Aad, rtol=0, atol=1e-12)
    assert np.allclose(B[0], Bad, rtol=0, atol=2e-9)
    # The plant's exact branch cancels near the switch; a step of 1e-4 keeps that noise
    # (~1e-13 / eps) and the truncation error (~eps^2 h^3) both below 1e-9.
    eps = 1e-4
    fd = np.column_stack([(np.subtract(pose_step(pose, twist + eps * e, h),
                                       pose_step(pose, twist - eps * e, h))) / (2 * eps)
                          for e in np.eye(3)])
    assert np.allclose(B[0], fd, rtol=0, atol=1e-8)


def test_jacobians_vectorised_over_the_horizon() -> None:
    rng = np.random.default_rng(3)
    poses = rng.uniform(-2, 2, (7, 3))
    twists = rng.uniform(-1, 1, (7, 3))
    h = np.array([0.01] + [0.1] * 6)
    A, B = pose_step_jacobians(poses, twists, h)
    for k in range(7):
        Ak, Bk = pose_step_jacobians(poses[k:k + 1], twists[k:k + 1], float(h[k]))
        assert np.array_equal(A[k], Ak[0]) and np.array_equal(B[k], Bk[0])


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(speeds, speeds, yaw_rates), min_size=1, max_size=6),
       st.floats(-7, 7), st.lists(steps, min_size=6, max_size=6))
def test_twist_between_inverts_the_step(twists: list[tuple[float, float, float]], phi0: float,
                                        hs: list[float]) -> None:
    """Rolling out the recovered twists reproduces the poses: the feed-forward plan is exact."""
    u = np.array(twists)
    h = np.array(hs[:u.shape[0]])
    # |w h| < pi keeps the inverse unique (a full turn per step is not a sensible plan).
    u[:, 2] = np.clip(u[:, 2], -3.0 / h, 3.0 / h)
    poses = np.vstack([[0.3, -0.2, phi0], rollout((0.3, -0.2, phi0), u, h)])
    back = twist_between(poses, h)
    assert np.allclose(back, u, rtol=0, atol=1e-9)


def test_linearisation_error_is_second_order() -> None:
    """The LTV prediction error about a nominal scales with the square of the deviation."""
    rng = np.random.default_rng(0)
    pose = np.array([0.2, -0.1, 0.7])
    ubar = np.array([0.3, -0.1, 0.8])
    d = rng.standard_normal(3)
    h = 0.1
    A, B = pose_step_jacobians(pose[None, :], ubar[None, :], h)
    errs = []
    for eps in (1e-2, 5e-3):
        lin = np.array(pose_step(pose, ubar, h)) + B[0] @ (eps * d)
        errs.append(np.max(np.abs(np.array(pose_step(pose, ubar + eps * d, h)) - lin)))
    assert 3.5 < errs[0] / errs[1] < 4.5
    assert math.isfinite(errs[0])


@settings(max_examples=150, deadline=None)
@given(st.floats(-7, 7), speeds, speeds, yaw_rates, steps, st.floats(-5, 5), st.floats(-5, 5),
       st.floats(-5, 5))
def test_curvature_is_the_hessian_of_the_step(phi: float, vx: float, vy: float, w: float,
                                              h: float, l1: float, l2: float, l3: float) -> None:
    """The LTV's analytic Hessian of ``lam' F`` against two independent references.

    Central differences of the (separately tested) Jacobians everywhere, and
    CasADi's AD of the CasADi step where ``|w h| >= 1e-2`` (below, AD of the
    exact branch loses digits to cancellation, ~1e-16 / (w h)^3 relative).
    """
    pose, twist, mult = np.array([0.1, -0.2, phi]), np.array([vx, vy, w]), np.array([l1, l2, l3])
    ours = pose_step_curvature(pose[None, :], twist[None, :], h, mult[None, :])[0]
    assert np.array_equal(ours, ours.T)

    def gradient(v: np.ndarray) -> np.ndarray:
        x = np.array([pose[0], pose[1], v[0]])
        A, B = pose_step_jacobians(x[None, :], v[None, 1:], h)
        return np.concatenate([[mult @ A[0][:, 2]], mult @ B[0]])

    v0 = np.concatenate([[phi], twist])
    eps = 1e-5
    fd = np.column_stack([(gradient(v0 + eps * e) - gradient(v0 - eps * e)) / (2 * eps)
                          for e in np.eye(4)])
    scale = 1.0 + np.abs(mult).max()
    assert np.allclose(ours, fd, rtol=0, atol=1e-7 * scale)
    if abs(w * h) >= 1e-2:
        lam = ca.SX.sym("lam", 3)
        v = ca.vertcat(_x[2], _u)
        L = ca.dot(lam, pose_step_casadi(_x, _u, _h))
        Hc = ca.Function("Hc", [_x, _u, _h, lam], [ca.densify(ca.hessian(L, v)[0])])
        assert np.allclose(ours, np.array(Hc(pose, twist, h, mult)), rtol=0, atol=1e-10 * scale)
