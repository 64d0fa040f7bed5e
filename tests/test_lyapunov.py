"""Lyapunov decrease of the high-priority task along the paper study (kinematic plant).

Position priority, sigma law: in continuous time ``V1 = 1/2 e_r' Kr e_r`` never increases.
In discrete time, with the twist held over a step of ``dt``,

    e_{k+1} = (I - s dt Kr) e_k + delta_k,
    |delta_k| <= dt^2 / 2 (max |rddot_d| + |v_k| |w_k|),

where ``s`` is the feedback weight and ``delta_k`` collects the reference's curvature and the
rotation of the body-frame command during the step. Since ``V1((I - s dt Kr) e) <= V1(e)``
for ``s dt ||Kr|| <= 2``, the increase per step is bounded by
``||Kr|| (|e_k| |delta_k| + |delta_k|^2 / 2)``: that is "integration accuracy", and the test
checks V1 against exactly this bound, and that the bound shrinks as ``dt^2``.
"""

from __future__ import annotations

import numpy as np
import pytest

from qpguide import make_controller, simulate
from qpguide.sim.result import SimResult
from tests.factories import PAPER_POSE0, paper_reference, volksbot

KR = 2.0
KPHI = 2.0


def _run(priority: str, dt: float) -> SimResult:
    robot = volksbot()
    c = make_controller("sigma", robot, priority=priority, kr=KR, kphi=KPHI)
    return simulate(robot, c, paper_reference(), PAPER_POSE0, 30.0, dt)


def _v1_increase_and_bound(res: SimResult, dt: float) -> tuple[np.ndarray, np.ndarray]:
    e = res.ref_r - res.pose[:, :2]
    V1 = 0.5 * KR * np.sum(e * e, axis=1)
    phi = res.pose[:-1, 2]
    c, s = np.cos(phi), np.sin(phi)
    vx, vy, w = res.twist.T
    v_inertial = np.hypot(c * vx - s * vy, s * vx + c * vy)
    rddot = 0.2**2 / 1.0  # circle of radius 1 m at 0.2 m/s
    delta = 0.5 * dt**2 * (rddot + v_inertial * np.abs(w))
    e_norm = np.hypot(e[:-1, 0], e[:-1, 1])
    bound = KR * (e_norm * delta + 0.5 * delta**2)
    return np.diff(V1), bound


def test_position_priority_v1_never_increases_beyond_integration_accuracy() -> None:
    res = _run("position", 0.01)
    dV, bound = _v1_increase_and_bound(res, 0.01)
    assert np.all(dV <= bound * (1 + 1e-9) + 1e-15)
    # While the wheels saturate, V1 strictly decreases.
    sat = res.saturated
    assert sat.sum() > 300  # several seconds of saturation at 100 Hz
    assert np.all(dV[sat & (res.e_r[:-1] > 0.05)] < 0)
    # The per-step slack is a discretisation effect: a 10x smaller step shrinks it ~100x.
    res_fine = _run("position", 0.001)
    _, bound_fine = _v1_increase_and_bound(res_fine, 0.001)
    assert bound_fine.max() < bound.max() / 50


def test_heading_priority_v2_never_increases() -> None:
    # Constant heading reference: e_phi_{k+1} = (1 - s Kphi dt) e_phi_k exactly.
    res = _run("heading", 0.01)
    V2 = 0.5 * KPHI * res.e_phi**2
    assert np.all(np.diff(V2) <= 1e-15)
    assert res.saturated.sum() > 100
    assert V2[-1] < 1e-20


@pytest.mark.parametrize("priority", ["position", "heading"])
def test_low_priority_task_may_wait_but_converges(priority: str) -> None:
    res = _run(priority, 0.01)
    assert res.e_r[-1] < 0.01 and abs(res.e_phi[-1]) < 0.01
