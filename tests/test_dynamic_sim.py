"""The multi-rate closed loop on the dynamic plant."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qpguide import compute_metrics, load_robot, make_controller, make_plant, simulate
from qpguide.errors import NonFiniteInputError, OptionError
from qpguide.lowlevel import LowLevelController, PIDServo
from qpguide.references import circle
from qpguide.robot.dynamics import body_dynamics, dynamic_model
from qpguide.robot.motor import quasi_static_current
from qpguide.sim.result import SimResult

MODELS = Path(__file__).resolve().parents[1] / "models"
POSE0 = (-1.0, -1.0, math.pi / 2)


@pytest.fixture(scope="module")
def volksbot():  # type: ignore[no-untyped-def]
    return load_robot(MODELS / "volksbot.toml")


@pytest.fixture(scope="module")
def ref():  # type: ignore[no-untyped-def]
    return circle(radius=1.0, speed=0.2, heading=0.0)


@pytest.mark.parametrize("lowlevel", ["pid", "computed_torque"])
def test_result_has_the_kinematic_type_and_dynamic_signals(volksbot, ref, lowlevel: str
                                                           ) -> None:  # type: ignore[no-untyped-def]
    c = make_controller("sigma", volksbot, priority="position")
    res = simulate(volksbot, c, ref, POSE0, 2.0, 0.01, plant="dynamic", lowlevel=lowlevel)
    kin = simulate(volksbot, c, ref, POSE0, 2.0, 0.01)
    assert type(res) is type(kin) is SimResult
    for name in SimResult.ARRAYS:
        assert getattr(res, name).shape == getattr(kin, name).shape, name
    K, N = 200, 3
    for key in ("voltage", "current", "torque", "traction_ratio"):
        assert res.signals[key].shape == (K, N)
    assert res.signals["pose_measured"].shape == (K, 3)
    np.testing.assert_allclose(res.signals["pose_measured"], res.pose[:-1])  # no noise/delay
    assert np.all(np.abs(res.signals["voltage"]) <= 24.0)
    assert np.all(np.abs(res.signals["current"]) <= 10.0 + 1e-12)
    assert res.meta["plant"] == "dynamic" and res.meta["lowlevel"] == lowlevel
    assert res.meta["traction_peak"] == pytest.approx(res.signals["traction_ratio"].max())
    assert res.meta["traction_exceeded"] == (res.meta["traction_peak"] > 1.0)
    assert res.meta["wheel_lift"] is False
    m = compute_metrics(res)
    assert m.traction_peak == res.meta["traction_peak"]
    assert math.isnan(compute_metrics(kin).traction_peak)
    assert res.e_r[-1] < res.e_r[0]  # it tracks


def test_npz_round_trip(volksbot, ref, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    c = make_controller("sigma", volksbot)
    res = simulate(volksbot, c, ref, POSE0, 0.5, 0.01, plant="dynamic", lowlevel="pid")
    res.to_npz(tmp_path / "r.npz")
    back = SimResult.from_npz(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.signals["traction_ratio"],
                                  res.signals["traction_ratio"])
    assert back.meta["traction_peak"] == res.meta["traction_peak"]


def test_unknown_and_bad_options_are_refused(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    c = make_controller("sigma", volksbot)
    with pytest.raises(TypeError, match="unknown option.*noise.*pose_noise"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic", noise=0.1)
    with pytest.raises(TypeError, match="bandwith"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic",
                 lowlevel_options={"bandwith": 3})
    with pytest.raises(ValueError, match="whole number of low-level periods"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic", lowlevel_rate=350.0)
    with pytest.raises(ValueError, match="delay"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic", delay=0.0005)
    for bad in (math.nan, math.inf, -0.001):
        with pytest.raises(ValueError, match=r"delay: must be finite and >= 0 \[s\]"):
            simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic", delay=bad)
    for bad_n in (2.7, 0, math.nan, "3", True):
        with pytest.raises(ValueError, match="substeps: must be an integer >= 1"):
            simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic", substeps=bad_n)
    res = simulate(volksbot, c, ref, POSE0, 0.02, 0.01, plant="dynamic", substeps=3.0)
    assert res.meta["substeps"] == 3
    with pytest.raises(ValueError, match="unknown value 'pd'"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic", lowlevel="pd")
    with pytest.raises(TypeError, match="only apply to plant='dynamic'"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, lowlevel="pid")


def test_noise_is_seeded_and_delay_delays(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    c = make_controller("sigma", volksbot)
    kw = {"plant": "dynamic", "lowlevel": "pid", "pose_noise": (0.01, 0.02)}
    a = simulate(volksbot, c, ref, POSE0, 1.0, 0.01, seed=3, **kw)
    b = simulate(volksbot, c, ref, POSE0, 1.0, 0.01, seed=3, **kw)
    d = simulate(volksbot, c, ref, POSE0, 1.0, 0.01, seed=4, **kw)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert np.abs(a.pose - d.pose).max() > 1e-6
    noise = a.signals["pose_measured"] - a.pose[:-1]
    assert np.std(noise[:, 0]) == pytest.approx(0.01, rel=0.25)
    assert np.std(noise[:, 2]) == pytest.approx(0.02, rel=0.25)
    late = simulate(volksbot, c, ref, POSE0, 1.0, 0.01, plant="dynamic", delay=0.03)
    np.testing.assert_allclose(late.signals["pose_measured"][3:], late.pose[:-4], atol=1e-15)
    np.testing.assert_allclose(late.signals["pose_measured"][:3], [POSE0] * 3)


def test_a_seed_is_an_integer_or_none(volksbot) -> None:  # type: ignore[no-untyped-def]
    for bad in (np.random.default_rng(1), np.random.SeedSequence(1), -1, 2.5, "3", True):
        with pytest.raises(OptionError, match="seed: must be an integer >= 0"):
            make_plant("dynamic", volksbot, feedback="odometry+camera", seed=bad)
    for ok in (None, 0, 7, np.int64(7)):
        run = make_plant("dynamic", volksbot, feedback="odometry+camera", seed=ok).start(
            POSE0, 0.01, 2)
        run.measured_pose()
    assert make_plant("dynamic", volksbot, seed=np.int64(7)).describe()["seed"] == 7


def test_the_wheel_speeds_of_a_step_stay_what_they_were(volksbot) -> None:  # type: ignore[no-untyped-def]
    """A run's ``qdot`` is a value, not a view of a buffer the next step overwrites."""
    run = make_plant("dynamic", volksbot).start((0.0, 0.0, 0.0), 0.01, 3)
    kept = []
    for k, cmd in enumerate(([1.0, 2.0, 3.0], [-3.0, 0.5, 2.0], [0.0, 0.0, 0.0])):
        run.measured_pose()
        run.advance(k, np.array(cmd))
        kept.append((run.qdot, np.array(run.qdot)))
    for live, copy in kept:
        np.testing.assert_array_equal(live, copy)


def test_fast_low_level_approaches_the_kinematic_plant(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    """Computed torque with Kd -> infinity (and no saturation) is the kinematic plant."""
    p = volksbot.require_dynamics()
    p = replace(p, motor=replace(p.motor, supply_voltage=p.motor.supply_voltage * 10,
                                 current_limit=p.motor.current_limit * 100))
    c = make_controller("sigma", volksbot, priority="position")
    kin = simulate(volksbot, c, ref, POSE0, 4.0, 0.01)
    gaps = []
    for kd in (30.0, 300.0, 3000.0):
        res = simulate(volksbot, c, ref, POSE0, 4.0, 0.01, plant="dynamic",
                       lowlevel="computed_torque", lowlevel_rate=1e4, params=p,
                       motor="quasi_static", lowlevel_options={"kd": kd})
        gaps.append(float(np.abs(res.pose - kin.pose).max()))
    # The lag of a first-order servo is 1/Kd: the gap shrinks in proportion.
    assert gaps[1] < gaps[0] / 5 and gaps[2] < gaps[1] / 5
    assert gaps[2] < 2e-3


def test_pid_step_exceeds_traction_and_is_flagged(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    """The paper scenario's initial command is a step; a plain PID demands more than mu N."""
    c = make_controller("sigma", volksbot, priority="position")
    res = simulate(volksbot, c, ref, POSE0, 1.0, 0.01, plant="dynamic", lowlevel="pid")
    assert res.meta["traction_peak"] > 1.0 and res.meta["traction_exceeded"]
    first = int(np.argmax(res.signals["traction_ratio"].max(axis=1) > 1.0))
    assert first < 20  # within the first 0.2 s, while the wheels spin up


@pytest.mark.parametrize("model", ["volksbot", "volksbot_offset", "robotino", "youbot", "omni4",
                                   "omni6"])
def test_every_model_file_runs_on_the_dynamic_plant(model: str) -> None:
    robot = load_robot(MODELS / f"{model}.toml")
    ref = circle(radius=0.5, speed=0.1, heading=0.0)
    for lowlevel in ("pid", "computed_torque"):
        c = make_controller("sigma", robot, priority="position")
        res = simulate(robot, c, ref, (0.4, 0.1, 0.2), 1.0, 0.01, plant="dynamic",
                       lowlevel=lowlevel)
        assert res.e_r[-1] < res.e_r[0]
        # A lifted wheel (ratio inf) is flagged as such; omni4's PID start lifts one.
        lifted = np.isinf(res.signals["traction_ratio"]).any()
        assert res.meta["wheel_lift"] == lifted
        assert lifted == (model == "omni4" and lowlevel == "pid")


def test_closed_loop_matches_an_independent_integration(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    """The simulator's three-rate loop against a plain re-implementation of it.

    Guidance every 10 ms on the true pose, a fresh PID every 1 ms on the wheel
    speeds ``J xi`` of the state, the plant integrated by ``solve_ivp`` of the
    numpy :func:`body_dynamics` over each period under the held voltage. Pose,
    twist, wheel speeds, voltages, currents and torques must all agree.
    """
    c = make_controller("sigma", volksbot, priority="position")
    res = simulate(volksbot, c, ref, POSE0, 0.2, 0.01, plant="dynamic", lowlevel="pid",
                   substeps=8)
    assert res.meta["motor"] == "quasi_static"
    model = dynamic_model(volksbot, motor_model="quasi_static")
    servo = PIDServo(model, 1e-3)
    c.reset()
    x = np.zeros(6)
    x[:3] = POSE0
    qd = [0.0, 0.0, 0.0]
    u = np.zeros(3)
    for k in range(20):
        q = c.command(k * 0.01, (x[0], x[1], x[2]), ref)
        np.testing.assert_allclose(res.qdot_cmd[k], q, atol=1e-6)
        for _ in range(10):
            u = np.array(servo.voltage(q.tolist(), [0.0] * 3, qd))
            x = solve_ivp(lambda t, y, u=u: body_dynamics(t, y, u, model), (0.0, 1e-3), x,
                          rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]
            qd = (model.J @ x[3:6]).tolist()
        np.testing.assert_allclose(res.pose[k + 1], x[:3], atol=1e-8)
        np.testing.assert_allclose(res.twist[k], x[3:6], atol=1e-7)
        np.testing.assert_allclose(res.qdot[k], qd, atol=1e-6)
        np.testing.assert_allclose(res.signals["voltage"][k], u, atol=1e-5)
        i = quasi_static_current(u, np.array(qd), model.params.motor)
        np.testing.assert_allclose(res.signals["current"][k], i, atol=1e-5)
        np.testing.assert_allclose(res.signals["torque"][k],
                                   model.params.motor.torque_gain * i, atol=1e-5)
    assert np.abs(res.qdot).max() > 1.0  # the wheels did spin up


class _BrokenLoop(LowLevelController):
    """A user-supplied loop that returns NaN after a while."""

    name = "broken"

    def reset(self) -> None:
        self.calls = 0

    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        self.calls += 1
        return [1.0, math.nan if self.calls > 25 else 1.0, 1.0]


def test_non_finite_voltage_from_the_low_level_loop_is_refused(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    """Before, NaN became -24 V in CasADi's clip and the run went on, finite and wrong."""
    model = dynamic_model(volksbot, motor_model="quasi_static")
    c = make_controller("sigma", volksbot)
    with pytest.raises(NonFiniteInputError,
                       match=r"low-level loop 'broken'.*\[nan\] for wheel\(s\) \[1\] at "
                             r"t = 0\.025 s"):
        simulate(volksbot, c, ref, POSE0, 0.1, 0.01, plant="dynamic",
                 lowlevel=_BrokenLoop(model, 1e-3))


def test_quasi_static_and_inductive_motors_agree(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    """The figures quoted in qpguide/sim/dynamic.py: paper scenario, 10 s.

    Measured: e_r differs by 8.4e-5 m (pid) and 3.4e-5 m (computed_torque);
    traction peaks by 0.3 % and 0.6 %.
    """
    for lowlevel, bound in (("pid", 1e-4), ("computed_torque", 4e-5)):
        runs = {}
        for motor in ("quasi_static", "inductive"):
            c = make_controller("sigma", volksbot, priority="position")
            runs[motor] = simulate(volksbot, c, ref, POSE0, 10.0, 0.01, plant="dynamic",
                                   lowlevel=lowlevel, motor=motor)
        a, b = runs["quasi_static"], runs["inductive"]
        gap = float(np.abs(a.e_r - b.e_r).max())
        assert 1e-6 < gap < bound  # close, and not identical: the inductance does act
        assert a.meta["traction_peak"] == pytest.approx(b.meta["traction_peak"], rel=0.01)


def test_wheel_lift_is_flagged(volksbot, ref) -> None:  # type: ignore[no-untyped-def]
    """A high centre of mass and the PID's start: a wheel loses its load."""
    p = replace(volksbot.require_dynamics(), com_height=0.6)
    c = make_controller("sigma", volksbot, priority="position")
    res = simulate(volksbot, c, ref, POSE0, 0.2, 0.01, plant="dynamic", lowlevel="pid",
                   params=p)
    assert res.meta["wheel_lift"] is True
    assert res.meta["traction_exceeded"] and math.isinf(res.meta["traction_peak"])
    assert np.isinf(res.signals["traction_ratio"]).any()
