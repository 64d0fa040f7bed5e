"""Traction-aware limits: the bounds against the rigid-body model, and the laws that use them."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from qpguide import make_controller, simulate
from qpguide.limits import traction_acceleration_limit, traction_model
from qpguide.robot.dynamics import dynamic_model, traction
from tests.factories import PAPER_POSE0, paper_reference, volksbot, youbot


def _ratio_at_rest(robot, qdd: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Traction ratio of the dynamics module when the wheels accelerate by ``qdd`` from rest.

    The torques that do it (N = 3: ``J`` invertible): the wheels' own inertia plus the
    ground torques that accelerate the chassis; voltages of the quasi-static motor.
    """
    model = dynamic_model(robot, motor_model="quasi_static")
    Jinv = np.linalg.inv(model.J)
    tau = model.Iw * qdd + Jinv.T @ model.Mb @ Jinv @ qdd
    mp = model.params.motor
    u = mp.resistance * tau / mp.torque_gain
    assert np.all(np.abs(u) < mp.supply_voltage)
    assert np.all(np.abs(tau / mp.torque_gain) < mp.current_limit)
    x = np.zeros(6)
    x[2] = 0.3
    return traction(0.0, x, u, model).ratio


def test_traction_limit_keeps_every_wheel_within_mu_n_and_is_tight() -> None:
    """Every vertex of the acceleration box stays within mu N (checked through the
    dynamics module's own traction function), and the worst one reaches it."""
    robot = volksbot()
    a = traction_acceleration_limit(robot)
    worst = 0.0
    for signs in itertools.product((-1.0, 1.0), repeat=robot.n_wheels):
        r = _ratio_at_rest(robot, np.array(signs) * a)
        assert np.all(r <= 1.0 + 1e-9)
        worst = max(worst, float(r.max()))
    assert worst == pytest.approx(1.0, abs=1e-9)
    # Beyond the bound some wheel would slip.
    assert max(float(_ratio_at_rest(robot, np.array(s) * 1.01 * a).max())
               for s in itertools.product((-1.0, 1.0), repeat=3)) > 1.0
    assert np.all(traction_acceleration_limit(robot, mu=0.3) < a)  # less grip, lower bound


def test_traction_rows_are_the_force_limits() -> None:
    """``G qdd <= h`` holds exactly where the ratio of the dynamics module is <= 1.

    Random samples fall 1 to 2 % or more from the boundary, so they alone would pass rows
    that are off by that much; samples scaled onto the boundary (``max(G qdd / h) = 1``)
    must put the most loaded wheel exactly at ``mu N``.
    """
    robot = volksbot()
    tm = traction_model(robot)
    G, h = tm.rows()
    rng = np.random.default_rng(3)
    for _ in range(200):
        qdd = rng.normal(scale=30.0, size=3)
        inside = bool(np.all(G @ qdd <= h))
        assert inside == bool(np.all(_ratio_at_rest(robot, qdd) <= 1.0))
        on_boundary = qdd / float(np.max(G @ qdd / h))
        assert float(np.max(G @ on_boundary / h)) == pytest.approx(1.0, abs=1e-12)
        assert float(_ratio_at_rest(robot, on_boundary).max()) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize(("name", "opts"), [("lexqp", {"traction": True}),
                                            ("mpc", {"traction": True, "horizon": 8}),
                                            ("lexqp", {"a_max": "traction"}),
                                            ("exact", {"a_max": "traction"})])
@pytest.mark.parametrize("robot_of", [volksbot, youbot])
def test_traction_aware_laws_command_only_what_the_floor_can_take(name, opts, robot_of
                                                                  ) -> None:  # type: ignore[no-untyped-def]
    robot = robot_of()
    law = make_controller(name, robot, **opts)
    res = simulate(robot, law, paper_reference(), PAPER_POSE0, 2.0, 0.01)
    dq = np.diff(np.vstack([np.zeros(robot.n_wheels), res.qdot_cmd]), axis=0)
    if opts.get("traction"):
        G, h = traction_model(robot).rows()
        assert np.all(dq @ G.T <= h * 0.01 * (1 + 1e-9) + 1e-12)
        used = dq @ G.T / (h * 0.01)  # fraction of each wheel's traction, per step
    else:
        a = traction_acceleration_limit(robot)
        assert np.all(np.abs(dq) <= a * 0.01 * (1 + 1e-12))
        used = np.abs(dq) / (a * 0.01)
    assert used.max() >= 0.99  # and the limit binds: the law does not just stay slow
    assert np.all(np.abs(res.qdot_cmd) <= robot.qdot_max)
    assert res.fallbacks == 0


def test_traction_aware_laws_cut_the_slip_on_mujoco() -> None:
    robot = volksbot()
    out = {}
    for label, opts in (("free", {}), ("aware", {"traction": True})):
        law = make_controller("lexqp", robot, **opts)
        res = simulate(robot, law, paper_reference(), PAPER_POSE0, 3.0, plant="mujoco",
                       lowlevel="computed_torque")
        out[label] = res.meta["slip_rms"]
    assert out["aware"] < out["free"] / 5  # measured 1.1 against 38 mm/s over these 3 s
