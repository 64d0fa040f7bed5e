"""Actuation timing on every plant: a late command, a late start, a wrong initial estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

import qpguide
from qpguide import make_controller, simulate
from qpguide.metrics import compute_metrics
from qpguide.references import circle, constant_pose
from qpguide.sim.plants import make_plant
from tests.factories import PAPER_POSE0, paper_reference, volksbot

ROBOT = volksbot()


def _commands(n: int, seed: int = 3) -> np.ndarray:
    """A seeded sequence of wheel commands within the Volksbot's limits [rad/s]."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-4.0, 4.0, size=(n, ROBOT.n_wheels))


def _drive(plant: str, dt: float, commands: np.ndarray, **options) -> tuple[np.ndarray, dict]:
    """Feed ``commands`` open loop; the true pose at every guidance instant, and the signals."""
    run = make_plant(plant, ROBOT, **options).start((0.1, -0.2, 0.3), dt, len(commands))
    poses = [run.pose]
    for k, q in enumerate(commands):
        run.measured_pose()
        run.advance(k, np.array(q))
        poses.append(run.pose)
    _, signals = run.finish()
    return np.array(poses), signals


def _shifted(commands: np.ndarray, periods: int) -> np.ndarray:
    return np.vstack([np.zeros((periods, commands.shape[1])), commands[:len(commands) - periods]])


def test_kinematic_delay_is_the_commands_shifted_by_hand() -> None:
    q = _commands(40)
    late, _ = _drive("kinematic", 0.01, q, actuation_delay=0.03)
    by_hand, _ = _drive("kinematic", 0.01, _shifted(q, 3))
    assert np.array_equal(late, by_hand)
    start, _ = _drive("kinematic", 0.01, q, start_delay=0.05)
    held = q.copy()
    held[:5] = 0.0
    assert np.array_equal(start, _drive("kinematic", 0.01, held)[0])
    both, _ = _drive("kinematic", 0.01, q, actuation_delay=0.02, start_delay=0.05)
    shifted = _shifted(q, 2)
    shifted[:5] = 0.0
    assert np.array_equal(both, _drive("kinematic", 0.01, shifted)[0])


@pytest.mark.parametrize("plant", ["dynamic", "mujoco"])
def test_motor_driven_delay_is_the_commands_shifted_by_hand(plant: str) -> None:
    """3 low-level periods of delay inside 10-period guidance steps, against a plant whose
    guidance period is one low-level period and whose commands are shifted by 3 periods."""
    K, ticks, d = 6, 10, 3
    q = _commands(K)
    late, signals = _drive(plant, 0.01, q, actuation_delay=0.003)
    per_tick = np.repeat(q, ticks, axis=0)
    by_hand, _ = _drive(plant, 0.001, _shifted(per_tick, d))
    start, _ = _drive(plant, 0.01, q, start_delay=0.014)
    held = per_tick.copy()
    held[:14] = 0.0
    held_by_hand = _drive(plant, 0.001, held)[0]
    _same_motion(late, by_hand[::ticks], plant)
    _same_motion(signals["pose_between"].reshape(-1, 3), by_hand[1:], plant)
    _same_motion(start, held_by_hand[::ticks], plant)


def _same_motion(a: np.ndarray, b: np.ndarray, plant: str) -> None:
    """Identical poses; on MuJoCo the heading, which the plant unwraps once per guidance
    step from the quaternion's yaw, sums its unwrapping increments over steps of another
    length in the by-hand plant, so it agrees to rounding (the positions to the bit)."""
    if plant != "mujoco":
        assert np.array_equal(a, b)
        return
    assert np.array_equal(a[:, :2], b[:, :2])
    np.testing.assert_allclose(a[:, 2], b[:, 2], rtol=0, atol=1e-14)


def test_timing_values_must_be_whole_periods_and_are_recorded() -> None:
    law = make_controller("sigma", ROBOT)
    ref = paper_reference()
    with pytest.raises(qpguide.OptionError, match=r"actuation_delay: 0\.0125 s is not a whole "
                       r"number of low-level periods \(0\.001 s\); use 0\.012 s or 0\.013 s"):
        simulate(ROBOT, law, ref, PAPER_POSE0, 0.1, plant="dynamic", actuation_delay=0.0125)
    with pytest.raises(qpguide.OptionError, match=r"start_delay: 0\.015 s is not a whole "
                       r"number of guidance periods \(0\.01 s\); use 0\.01 s or 0\.02 s"):
        simulate(ROBOT, law, ref, PAPER_POSE0, 0.1, start_delay=0.015)
    for bad in (-0.01, math.nan, "soon"):
        with pytest.raises(qpguide.OptionError, match="actuation_delay"):
            make_plant("dynamic", ROBOT, actuation_delay=bad)
    res = simulate(ROBOT, law, ref, PAPER_POSE0, 0.1, plant="dynamic", actuation_delay=0.02,
                   start_delay=0.05)
    assert res.meta["actuation_delay"] == 0.02 and res.meta["start_delay"] == 0.05
    plant = make_plant("mujoco", ROBOT, start_delay=0.1)
    assert plant.describe()["start_delay"] == 0.1
    kin = make_plant("kinematic", ROBOT, actuation_delay=0.02)
    assert kin.describe() == {"plant": "kinematic", "actuation_delay": 0.02, "start_delay": 0.0}
    assert make_plant("kinematic", ROBOT).describe() == {"plant": "kinematic"}
    res = simulate(ROBOT, law, ref, PAPER_POSE0, 0.1, actuation_delay=0.02)
    assert res.meta["actuation_delay"] == 0.02


def test_a_kinematic_delay_records_the_twist_the_wheels_realised() -> None:
    law = make_controller("sigma", ROBOT)
    res = simulate(ROBOT, law, paper_reference(), PAPER_POSE0, 0.2, actuation_delay=0.03)
    assert np.all(res.twist[:3] == 0.0) and np.all(res.pose[:4] == res.pose[0])
    expected = (ROBOT.J_pinv @ res.qdot_cmd[:-3].T).T
    assert np.allclose(res.twist[3:], expected, atol=1e-15)


def test_estimate_error_starts_the_odometry_off_the_truth() -> None:
    law = make_controller("sigma", ROBOT)
    err = (0.05, -0.02, 0.1)
    res = simulate(ROBOT, law, paper_reference(), PAPER_POSE0, 0.05, plant="dynamic",
                   feedback="odometry", estimate_error=err)
    assert np.array_equal(res.signals["pose_measured"][0],
                          np.array(PAPER_POSE0) + np.array(err))
    assert res.meta["estimate_error"] == list(err)
    with pytest.raises(qpguide.OptionError, match="estimate_error: .*feedback='truth'.*use "
                       "feedback='odometry'"):
        make_plant("dynamic", ROBOT, estimate_error=err)
    with pytest.raises(qpguide.OptionError, match="estimate_error: the kinematic plant feeds "
                       "back the true pose"):
        make_plant("kinematic", ROBOT, estimate_error=err)
    with pytest.raises(qpguide.OptionError, match=r"estimate_error: must be \(dx"):
        make_plant("dynamic", ROBOT, feedback="odometry", estimate_error=(0.1, 0.2))
    make_plant("kinematic", ROBOT, estimate_error=(0.0, 0.0, 0.0))


def test_unknown_options_say_which_plant_has_them() -> None:
    with pytest.raises(qpguide.UnknownOptionError, match=r"simulate\(plant='kinematic'\): "
                       r"unknown option\(s\) start_dealy; the options of plant='kinematic': "
                       r"actuation_delay, start_delay, estimate_error"):
        make_plant("kinematic", ROBOT, start_dealy=0.5)
    with pytest.raises(qpguide.UnknownOptionError, match=r"feedback only apply to "
                       r"plant='dynamic' or plant='mujoco', not 'kinematic'"):
        make_plant("kinematic", ROBOT, feedback="odometry")
    with pytest.raises(qpguide.UnknownOptionError, match=r"floor_friction only apply to "
                       r"plant='mujoco', not 'dynamic'"):
        make_plant("dynamic", ROBOT, floor_friction=0.5)


def test_a_start_delay_grows_the_position_error_and_both_still_settle() -> None:
    """The paper's start on the dynamic plant with PID, sigma, position priority."""
    out = {}
    for delay in (0.0, 0.5):
        law = make_controller("sigma", ROBOT, priority="position", kr=2.0, kphi=2.0)
        res = simulate(ROBOT, law, circle(1.0, 0.2), PAPER_POSE0, 15.0, plant="dynamic",
                       lowlevel="pid", start_delay=delay)
        out[delay] = compute_metrics(res)
    late, prompt = out[0.5], out[0.0]
    assert prompt.growth_e_r < 0.002
    assert late.growth_e_r > 0.03  # several centimetres: the reference leaves at 0.2 m/s
    assert late.growth_e_r < 0.2 * 0.5  # at most what the reference travels meanwhile
    for m in (late, prompt):
        assert math.isfinite(m.settle_position) and math.isfinite(m.settle_heading)
    assert late.settle_position > prompt.settle_position


def test_a_start_delay_holds_the_robot_at_rest() -> None:
    law = make_controller("sigma", ROBOT)
    res = simulate(ROBOT, law, constant_pose((1.0, 0.0)), (0.0, 0.0, 0.0), 0.3,
                   plant="dynamic", start_delay=0.2)
    assert np.all(res.pose[:21] == 0.0) and np.any(res.pose[25:] != 0.0)
    assert np.all(res.qdot_cmd[:20] != 0.0)  # the guidance keeps computing
