"""Slow wheel servos: PI designs down to 0.5 rad/s, checked with python-control directly."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from qpguide import make_controller, simulate
from qpguide.lowlevel.pid_design import BANDWIDTH_TOLERANCE, design_for_model
from qpguide.references import constant_pose
from qpguide.robot.dynamics import dynamic_model, joint_space_matrices
from tests.factories import volksbot

pytestmark = pytest.mark.filterwarnings("ignore:stability_margins:UserWarning")

ROBOT = volksbot()
MODEL = dynamic_model(ROBOT)
TS = MODEL.params.lowlevel.period
CHECK_TOLERANCE = 2e-3
"""Relative bandwidth error allowed here: the design's own tolerance plus this test's grid."""


def _loop(kp: float, ki: float) -> tuple[control.TransferFunction, control.TransferFunction]:
    """``L(z) = (Kp + Ki Ts z / (z - 1)) P(z)`` written out from the wheel's equations."""
    mp = MODEL.params.motor
    inertia, _ = joint_space_matrices(MODEL, 0.0)
    kt = float(mp.torque_gain[0])
    ke = float(mp.emf_gain[0])
    R = float(mp.resistance[0])
    L = 0.0 if MODEL.quasi_static else float(mp.inductance[0])
    f = float(MODEL.params.wheel.viscous_friction[0])
    I = float(inertia[0, 0])
    den = np.polyadd(np.polymul([L, R], [I, f]), [kt * ke])
    P = control.tf([kt], np.trim_zeros(den, "f"))
    Pd = control.sample_system(P, TS, method="zoh")
    C = control.tf([kp + ki * TS, -kp], [1.0, -1.0], TS)
    return C * Pd, P


@pytest.mark.parametrize("bandwidth", [0.5, 1.0, 2.0, 5.0])
def test_low_bandwidth_designs_reach_the_target_with_positive_margins(bandwidth: float) -> None:
    d = design_for_model(MODEL, TS, bandwidth=bandwidth)[0]
    assert d.method == "pole_cancellation"
    g = d.gains
    assert g.kp > 0 and g.ki > 0 and g.kd == 0
    L, P = _loop(g.kp, g.ki)
    gm, pm, _, _ = control.margin(L)
    assert pm > 0.0 and (gm > 0.0 or math.isinf(gm))
    assert pm >= d.phase_margin - 0.1  # at least the target (near 90 deg)
    T = control.feedback(L, 1)
    assert np.all(np.abs(control.poles(T)) < 1.0)
    w = np.geomspace(bandwidth / 10.0, bandwidth * 10.0, 40001)
    mag = np.abs(control.frequency_response(T, w).complex).ravel()
    dc = abs(complex(control.evalfr(T, 1.0)))
    below = np.flatnonzero(mag < dc / math.sqrt(2.0))
    w3 = float(w[below[0]])
    assert w3 == pytest.approx(bandwidth, rel=CHECK_TOLERANCE)
    # the PI's zero sits on the motor's pole
    pole = float(np.min(np.abs(np.real(control.poles(P)))))
    assert g.ki / g.kp == pytest.approx(pole, rel=1e-9)
    assert abs(d.achieved.bandwidth / bandwidth - 1.0) <= BANDWIDTH_TOLERANCE


def test_above_the_pole_the_margin_design_is_kept() -> None:
    d = design_for_model(MODEL, TS, bandwidth=30.0)[0]
    assert d.method == "phase_margin"
    gm, pm, _, _ = control.margin(_loop(d.gains.kp, d.gains.ki)[0])
    assert pm == pytest.approx(d.phase_margin, abs=0.2)


@pytest.mark.parametrize("bandwidth, low, high", [(0.5, 0.25, 0.45), (1.0, 0.5, 0.7)])
def test_a_slow_servo_runs_on_the_dynamic_plant(bandwidth: float, low: float,
                                                high: float) -> None:
    """After 1 s a servo of bandwidth b has covered about 1 - exp(-b) of a held command
    (0.39 at 0.5 rad/s, 0.63 at 1 rad/s; the command drifts a little as the robot moves,
    hence the ranges, which tell the two bandwidths and the model's 30 rad/s apart)."""
    law = make_controller("sigma", ROBOT)
    res = simulate(ROBOT, law, constant_pose((0.5, 0.0)), (0.0, 0.0, 0.0), 1.0,
                   plant="dynamic", lowlevel="pid", lowlevel_options={"bandwidth": bandwidth})
    assert res.meta["lowlevel_options"]["bandwidth"] == pytest.approx(bandwidth, rel=1e-3)
    covered = np.abs(res.qdot[-1]) / np.abs(res.qdot_cmd[-1])
    assert np.all((low < covered) & (covered < high)), covered
