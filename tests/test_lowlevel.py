"""Low-level loops: PID design and its verification, anti-windup, computed torque."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qpguide import ModelError, load_robot
from qpguide.lowlevel import ComputedTorque, PIDServo, make_lowlevel
from qpguide.lowlevel.loop import analyse_loop
from qpguide.lowlevel.pid_design import (
    PIDGains,
    controller_tf,
    design_for_model,
    design_miss,
    design_pid,
    modal_figures,
    wheel_plant,
)
from qpguide.robot.dynamics import body_dynamics, dynamic_model
from qpguide.robot.loader import parse_robot
from qpguide.schema import read_toml

MODELS = Path(__file__).resolve().parents[1] / "models"
TS = 1e-3
# Volksbot wheel on the diagonal of I: eta G kt, ke G, R, L, I_hh, f.
PLANT = (0.85 * 8 * 0.0302, 0.0302 * 8, 0.611, 0.119e-3, 0.0106846, 2e-3)


@pytest.fixture(scope="module")
def volksbot_model():  # type: ignore[no-untyped-def]
    return dynamic_model(load_robot(MODELS / "volksbot.toml"))


def test_loop_analysis_on_a_loop_with_known_margins() -> None:
    """``L = k Ts / (z (z - 1))``: an integrator and a one-sample delay, solved by hand."""
    Ts, kTs = 0.01, 0.5
    L = control.tf([kTs], [1.0, -1.0, 0.0], Ts)
    fig = analyse_loop(L)
    # Phase crossover where -90 - 1.5 w Ts = -180: w = pi / (3 Ts), |L| = k Ts there.
    assert fig.phase_crossover == pytest.approx(math.pi / (3 * Ts), rel=1e-9)
    assert fig.gain_margin == pytest.approx(1 / kTs, rel=1e-9)
    # Gain crossover: k Ts / (2 sin(w Ts / 2)) = 1.
    th = 2 * math.asin(kTs / 2)
    assert fig.crossover == pytest.approx(th / Ts, rel=1e-9)
    assert fig.phase_margin == pytest.approx(90 - 1.5 * math.degrees(th), abs=1e-7)
    # The gain margin is real: at k Ts * GM the closed loop has a pole on the unit circle.
    closed = control.feedback(control.tf([kTs * fig.gain_margin], [1.0, -1.0, 0.0], Ts), 1)
    assert np.abs(control.poles(closed)).max() == pytest.approx(1.0, abs=1e-9)
    assert fig.stable


@pytest.mark.parametrize("bandwidth,pm", [(30.0, 60.0), (60.0, 45.0), (15.0, 70.0)])
def test_pid_design_meets_bandwidth_and_phase_margin(bandwidth: float, pm: float) -> None:
    d = design_pid(PLANT, TS, bandwidth, pm)
    assert d.gains.kd == 0 and d.gains.kp > 0 and d.gains.ki > 0
    # Verified independently: the loop evaluated at its crossover.
    Pd = control.sample_system(wheel_plant(*PLANT), TS, method="zoh")
    L = controller_tf(d.gains, TS) * Pd
    v = complex(L(np.exp(1j * d.achieved.crossover * TS)))
    assert abs(v) == pytest.approx(1.0, abs=1e-9)
    assert 180 + math.degrees(np.angle(v)) == pytest.approx(pm, abs=0.1)
    assert d.achieved.phase_margin == pytest.approx(pm, abs=0.1)
    assert d.achieved.bandwidth == pytest.approx(bandwidth, rel=1e-3)
    assert d.achieved.stable


def test_pid_design_refuses_the_impossible() -> None:
    with pytest.raises(ValueError, match="lower the bandwidth"):
        design_pid(PLANT, TS, 2000.0, 60.0)
    for pm in (0.0, 180.0, 200.0):
        with pytest.raises(ValueError,
                           match=r"phase_margin: must be a finite number in \(0, 180\)"):
            design_pid(PLANT, TS, 30.0, pm)
    # Beyond 180 deg plus the plant's phase at the crossover no PI with positive gains helps.
    with pytest.raises(ValueError, match="no PI reaches.*phase margin 110"):
        design_pid(PLANT, TS, 30.0, 110.0)


def test_pi_exceeds_90_degrees_of_phase_margin_on_the_wheel() -> None:
    """The wheel lags less than 90 deg at 30 rad/s, so a PI reaches 95 deg (no 90 deg limit)."""
    d = design_pid(PLANT, TS, 30.0, 95.0)
    Pd = control.sample_system(wheel_plant(*PLANT), TS, method="zoh")
    v = complex((controller_tf(d.gains, TS) * Pd)(np.exp(1j * d.achieved.crossover * TS)))
    assert abs(v) == pytest.approx(1.0, abs=1e-9)
    assert 180 + math.degrees(np.angle(v)) == pytest.approx(95.0, abs=0.1)
    assert d.achieved.bandwidth == pytest.approx(30.0, rel=1e-3) and d.achieved.stable


def test_phase_margin_field_is_checked_once_naming_the_file() -> None:
    data = read_toml(MODELS / "volksbot.toml", ModelError)
    data["dynamics"]["lowlevel"]["pid_phase_margin"] = 95.0
    assert parse_robot(data, "v.toml").require_dynamics().lowlevel.pid_phase_margin == 95.0
    data["dynamics"]["lowlevel"]["pid_phase_margin"] = 190.0
    with pytest.raises(ModelError, match=r"v\.toml: field 'dynamics\.lowlevel\."
                                         r"pid_phase_margin': must be a finite number in "
                                         r"\(0, 180\)"):
        parse_robot(data, "v.toml")


def test_design_verification_checks_the_bandwidth(monkeypatch: pytest.MonkeyPatch) -> None:
    """A design whose verified bandwidth misses the target is refused, like a missed margin."""
    import qpguide.lowlevel.pid_design as pid

    real = pid.analyse_loop

    def off_by_a_fifth(loop: object) -> object:
        fig = real(loop)
        return replace(fig, bandwidth=1.2 * fig.bandwidth)

    pid._design_cached.cache_clear()
    monkeypatch.setattr(pid, "analyse_loop", off_by_a_fifth)
    try:
        with pytest.raises(ValueError, match="verification failed.*bandwidth 36"):
            design_pid(PLANT, TS, 30.0, 60.0)
    finally:
        pid._design_cached.cache_clear()


def _wheel_params_of(model, inertia: float) -> tuple[float, ...]:  # type: ignore[no-untyped-def]
    mp, w = model.params.motor, model.params.wheel
    return (float(mp.torque_gain[0]), float(mp.emf_gain[0]), float(mp.resistance[0]),
            float(mp.inductance[0]), inertia, float(w.viscous_friction[0]))


def _simulate_wheel(servo: PIDServo, plant: tuple[float, ...], r: float, duration: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The servo's own code on one wheel, the plant integrated accurately between samples."""
    kt, ke, R, L, inertia, f = plant

    def rhs(t: float, x: np.ndarray, u: float) -> list[float]:
        i, qd = x
        return [(u - R * i - ke * qd) / L, (kt * i - f * qd) / inertia]

    x = np.zeros(2)
    n = round(duration / TS)
    ys = np.empty(n + 1)
    us = np.empty(n)
    ys[0] = 0.0
    for k in range(n):
        u = servo.voltage([r], [0.0], [float(x[1])])[0]
        us[k] = u
        x = solve_ivp(rhs, (0, TS), x, args=(u,), rtol=1e-10, atol=1e-12).y[:, -1]
        ys[k + 1] = x[1]
    return ys, us


def test_pid_meets_its_designed_rise_time(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    d = design_pid(PLANT, TS, 30.0, 60.0)
    servo = PIDServo(volksbot_model, TS, gains=d.gains)
    servo.n_wheels = 1  # drive wheel 0 alone, on its design plant
    ys, us = _simulate_wheel(servo, PLANT, 0.5, 0.4)  # small step: never saturates
    assert np.abs(us).max() < 24.0
    t = np.arange(ys.size) * TS
    y = ys / 0.5

    def cross(level: float) -> float:
        k = int(np.argmax(y >= level))
        return float(t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * TS)

    assert cross(0.9) - cross(0.1) == pytest.approx(d.achieved.rise_time, rel=0.01)
    assert y[-1] == pytest.approx(1.0, abs=0.01)


def test_anti_windup_limits_overshoot(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    d = design_pid(PLANT, TS, 30.0, 60.0)
    big = 90.0  # needs more than the 24 V supply: the integrator would wind up
    out = {}
    for aw in (True, False):
        servo = PIDServo(volksbot_model, TS, gains=d.gains, anti_windup=aw)
        servo.n_wheels = 1
        ys, us = _simulate_wheel(servo, PLANT, big, 0.8)
        assert np.abs(us).max() == pytest.approx(24.0)
        out[aw] = ys.max() / big - 1
    assert out[True] < 0.5 * out[False]
    assert out[False] > 0.05


def _reverse_wheel(servo: PIDServo, plant: tuple[float, ...], imax: float, speed: float,
                   settle: float, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One quasi-static wheel with the driver's current limit, reversed from +speed to -speed.

    ``I qddot = kt clip((u - ke qdot) / R, -imax, imax) - f qdot``, fixed-step RK4
    (50 us) between samples. Returns wheel speed, voltage and current per sample
    of the reversal.
    """
    kt, ke, R, _, inertia, f = plant

    def qdd(qd: float, u: float) -> float:
        i = min(imax, max(-imax, (u - ke * qd) / R))
        return (kt * i - f * qd) / inertia

    n_sub = 20
    h = TS / n_sub
    qd = 0.0
    ys, us, cs = [], [], []
    for k in range(round((settle + duration) / TS)):
        r = speed if k * TS < settle else -speed
        u = servo.voltage([r], [0.0], [qd])[0]
        if k * TS >= settle:
            ys.append(qd)
            us.append(u)
            cs.append(min(imax, max(-imax, (u - ke * qd) / R)))
        for _ in range(n_sub):
            k1 = qdd(qd, u)
            k2 = qdd(qd + 0.5 * h * k1, u)
            k3 = qdd(qd + 0.5 * h * k2, u)
            k4 = qdd(qd + h * k3, u)
            qd += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(ys), np.array(us), np.array(cs)


def test_anti_windup_acts_on_the_current_limit(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    """Reversing +8.5 -> -8.5 rad/s: the 10 A limit binds, the 24 V supply never does.

    Back-calculation against the supply alone would leave both runs identical;
    against the current limit's voltage band it cuts the overshoot.
    """
    d = design_for_model(volksbot_model, TS)[0]
    plant = _wheel_params_of(volksbot_model, d.inertia)
    out = {}
    for aw in (True, False):
        servo = PIDServo(volksbot_model, TS, anti_windup=aw)
        servo.n_wheels = 1  # wheel 0 alone, on its design plant
        ys, us, cs = _reverse_wheel(servo, plant, 10.0, 8.5, 0.8, 0.8)
        assert np.abs(us).max() < 24.0  # the supply never clips
        assert np.abs(cs).max() == pytest.approx(10.0)  # the driver limit does
        out[aw] = -ys.min() / 8.5 - 1.0  # overshoot beyond -8.5 rad/s
        assert ys[-1] == pytest.approx(-8.5, abs=0.05)
    # Measured: 49 % overshoot without, 29 % with back-calculation (Tt = Ti = 40 ms,
    # is slow against the 0.1 s the reversal spends at the limit).
    assert out[False] > 0.4
    assert out[True] < 0.7 * out[False]


def test_anti_windup_acts_on_the_current_limit_in_the_inductive_plant(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    """The same on the full coupled plant with inductive motors (driver clips the current).

    Sideways translation reversed (wheel speeds 0, +8.5, -8.5 -> 0, -8.5, +8.5 rad/s):
    the current limit binds, the voltage stays far below 24 V.
    """
    from qpguide.robot.dynamics import casadi_plant_step

    model = dynamic_model(volksbot_model.robot, motor_model="inductive")
    step = casadi_plant_step(model, TS)
    q = model.J @ np.array([0.0, 1.0, 0.0])
    q *= 8.5 / np.abs(q).max()
    out = {}
    for aw in (True, False):
        servo = PIDServo(model, TS, anti_windup=aw)
        x = np.zeros(model.n_states)
        qd = [0.0] * 3
        vy, currents, volts = [], [], []
        for k in range(1600):
            u = servo.voltage((q if k < 800 else -q).tolist(), [0.0] * 3, qd)
            x, aux, _ = (np.asarray(v).ravel() for v in step(x, u, np.zeros(3)))
            qd = aux[:3].tolist()
            if k >= 800:
                vy.append(x[4])
                currents.append(aux[3:6])
                volts.append(u)
        assert np.abs(volts).max() < 12.0
        assert np.abs(currents).max() == pytest.approx(10.0)
        final = vy[-1]
        assert final == pytest.approx(-8.5 / np.abs(model.J[:, 1]).max(), rel=5e-3)  # settled
        out[aw] = min(vy) / final - 1.0
    # Measured: 58 % overshoot of the sideways speed without, 33 % with.
    assert out[False] > 0.5
    assert out[True] < 0.7 * out[False]


def test_decentralised_pid_misses_its_design_on_the_coupled_modes(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    """The known trap: with the 1:8 gear the chassis couples the wheels."""
    d = design_for_model(volksbot_model, TS)[0]
    modes = modal_figures(volksbot_model, d)
    assert modes is not None
    labels = sorted(m.label for m in modes)
    assert labels == ["rotation", "translation", "translation"]
    rot = next(m for m in modes if m.label == "rotation").achieved
    tra = next(m for m in modes if m.label == "translation").achieved
    assert rot.bandwidth > 1.4 * d.bandwidth  # rotation mode much faster than designed
    assert tra.phase_margin < d.phase_margin - 5.0  # translation modes less damped
    # With a gear of 1:80 (the same motor, reflected inertia 100x) the design holds.
    robot = volksbot_model.robot
    p = robot.require_dynamics()
    geared = replace(p, motor=replace(p.motor, gear_ratio=p.motor.gear_ratio * 10))
    m80 = dynamic_model(robot, geared)
    d80 = design_for_model(m80, TS, bandwidth=250.0)[0]  # above its faster open-loop pole
    modes80 = modal_figures(m80, d80)
    assert modes80 is not None
    miss8, miss80 = design_miss(d, modes), design_miss(d80, modes80)
    assert miss8 > 0.5  # 58 %: the rotation mode's bandwidth
    assert miss80 < 0.1 and miss80 < miss8 / 5


def test_make_lowlevel_refuses_unknown_names_and_options(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="unknown value 'lqr'"):
        make_lowlevel("lqr", volksbot_model, TS)
    with pytest.raises(TypeError, match="unknown option.*bandwith.*bandwidth"):
        make_lowlevel("pid", volksbot_model, TS, bandwith=30.0)
    with pytest.raises(TypeError, match="kp"):
        make_lowlevel("computed_torque", volksbot_model, TS, kp=3.0)
    assert isinstance(make_lowlevel("computed_torque", volksbot_model, TS, kd=50.0),
                      ComputedTorque)
    with pytest.raises(ValueError, match="kp"):
        PIDGains(kp=-1.0, ki=1.0)


def _smooth_reference(model, t: float) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    xi = np.array([0.3 * math.sin(t), 0.2 * math.cos(2 * t), 0.5 * math.sin(0.5 * t)])
    xid = np.array([0.3 * math.cos(t), -0.4 * math.sin(2 * t), 0.25 * math.cos(0.5 * t)])
    return model.J @ xi, model.J @ xid


@pytest.mark.parametrize("n_wheels_model", ["volksbot", "omni4"])
def test_computed_torque_with_exact_model_tracks_to_1e6(n_wheels_model: str) -> None:
    """Continuous closed loop: the law cancels the dynamics exactly, through the motor."""
    robot = load_robot(MODELS / f"{n_wheels_model}.toml")
    p = robot.require_dynamics()
    # The largest plausible supply (1000 V) and a 100x current limit: nothing saturates.
    p = replace(p, motor=replace(p.motor, supply_voltage=np.full_like(p.motor.supply_voltage,
                                                                      1000.0),
                                 current_limit=p.motor.current_limit * 100))
    model = dynamic_model(robot, p, motor_model="quasi_static")
    errors = {}
    for factor in (1.0, 1.3):
        ct = ComputedTorque(model, TS, kd=20.0, mass_factor=factor, inertia_factor=factor,
                            friction_factor=factor)

        def rhs(t: float, x: np.ndarray, ct: ComputedTorque = ct) -> np.ndarray:
            qd = (model.J @ x[3:6]).tolist()
            r, rd = _smooth_reference(model, t)
            u = ct.voltage(r.tolist(), rd.tolist(), qd)
            return body_dynamics(t, x, np.array(u), model)

        x0 = np.zeros(6)
        x0[3:6] = model.J_pinv @ _smooth_reference(model, 0.0)[0]
        ts = np.linspace(0, 5.0, 51)
        sol = solve_ivp(rhs, (0, 5.0), x0, t_eval=ts, rtol=1e-11, atol=1e-12, method="DOP853")
        err = max(float(np.abs(model.J @ sol.y[3:6, k] - _smooth_reference(model, t)[0]).max())
                  for k, t in enumerate(ts))
        errors[factor] = err
    assert errors[1.0] < 1e-6
    assert errors[1.3] > 1e-3  # a wrong model does show (so the 1e-6 is not vacuous)


def _wheel_step_response(model, servo, twist_ref: np.ndarray, duration: float  # type: ignore[no-untyped-def]
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Drive the full nonlinear plant with the servo towards a constant wheel-speed reference."""
    from qpguide.robot.dynamics import casadi_plant_step

    step = casadi_plant_step(model, TS)
    ref = (model.J @ twist_ref).tolist()
    x = np.zeros(model.n_states)
    peak = np.zeros(model.n_wheels)
    qd = [0.0] * model.n_wheels
    out = [np.zeros(3)]
    for _ in range(round(duration / TS)):
        u = servo.voltage(ref, [0.0] * model.n_wheels, qd)
        x, aux, _ = (np.asarray(v).ravel() for v in step(x, u, peak))
        qd = aux[:model.n_wheels].tolist()
        out.append(x[3:6].copy())
    return np.arange(len(out)) * TS, np.array(out)


def _rise(t: np.ndarray, y: np.ndarray) -> float:
    y = y / y[-1]
    k1, k9 = int(np.argmax(y >= 0.1)), int(np.argmax(y >= 0.9))
    t1 = t[k1 - 1] + (0.1 - y[k1 - 1]) / (y[k1] - y[k1 - 1]) * TS
    t9 = t[k9 - 1] + (0.9 - y[k9 - 1]) / (y[k9] - y[k9 - 1]) * TS
    return float(t9 - t1)


def test_coupled_modes_show_in_the_nonlinear_plant(volksbot_model) -> None:  # type: ignore[no-untyped-def]
    """A rotation step rises faster, a translation step slower, than the per-wheel design."""
    robot = volksbot_model.robot
    p = robot.require_dynamics()
    p = replace(p, wheel=replace(p.wheel, coulomb_friction=p.wheel.coulomb_friction * 0))
    model = dynamic_model(robot, p, motor_model="inductive")
    servo = PIDServo(model, TS)
    d = servo.designs[0] if servo.designs else None
    assert d is not None
    modes = {m.label: m.achieved for m in modal_figures(model, d) or []}
    t, tw = _wheel_step_response(model, servo, np.array([0.0, 0.0, 0.5]), 0.6)
    rot = _rise(t, tw[:, 2])
    servo.reset()
    t, tw = _wheel_step_response(model, servo, np.array([0.1, 0.0, 0.0]), 0.6)
    tra = _rise(t, tw[:, 0])
    assert rot == pytest.approx(modes["rotation"].rise_time, rel=0.03)
    assert tra == pytest.approx(modes["translation"].rise_time, rel=0.03)
    assert rot < 0.8 * d.achieved.rise_time < tra


def test_check_model_labels_the_substeps_by_motor_model() -> None:
    """A quasi-static model (L = 0) has no inductive substep count to print."""
    from qpguide.lowlevel.describe import describe_dynamics

    data = read_toml(MODELS / "volksbot.toml", ModelError)
    text = describe_dynamics(parse_robot(data, "v.toml"))
    assert "substeps per period: 11 (inductive), 1 (quasi-static)" in text
    data["dynamics"]["motor"]["inductance"] = 0.0
    text = describe_dynamics(parse_robot(data, "v.toml"))
    assert "(inductive)" not in text
    assert "substeps per period: 1 (quasi-static motors, L = 0)" in text


def test_check_model_names_each_coupled_mode_once(capsys: pytest.CaptureFixture[str]) -> None:
    """The Volksbot's two translation modes share one inertia: one line, counted; and a
    worst direction of -1e-17 rad prints as 0.0 deg, not -0.0."""
    from qpguide.cli import main

    assert main(["check-model", str(MODELS / "volksbot.toml")]) == 0
    text = capsys.readouterr().out
    assert text.count("translation (x2) inertia") == 1
    assert text.count("translation inertia") == 0 and "-0.0 deg" not in text


@pytest.mark.parametrize("motor", [None, "quasi_static", "inductive"])
def test_check_model_gives_the_pid_gains_a_plant_runs_with(motor: str | None) -> None:
    """The gains ``check-model`` prints first are those of a plant at the model's rate with
    the default motor model; the other motor model's gains are on their own labelled line."""
    from qpguide.lowlevel.describe import describe_dynamics
    from qpguide.sim import make_plant

    robot = load_robot(MODELS / "volksbot.toml")
    plant = make_plant("dynamic", robot, lowlevel="pid", motor=motor)
    Ts = plant.timing(0.01).period
    model = plant.motor_model(Ts)
    servo = plant.lowlevel_loop(model, Ts)
    assert isinstance(servo, PIDServo) and servo.designs is not None
    g = servo.designs[0].gains
    gains = f"Kp {g.kp:.4g} V s/rad, Ki {g.ki:.4g} V/rad"
    text = describe_dynamics(robot).splitlines()
    first = next(i for i, line in enumerate(text) if "every wheel: Kp" in line)
    other = next(line for line in text if "with the plant option motor = " in line)
    # L / R = 0.19 ms <= 0.25 ms at 1 kHz: the plants run quasi-static motors by default
    assert model.motor_model == ("quasi_static" if motor is None else motor)
    if model.motor_model == "quasi_static":
        assert gains in text[first] and "for the quasi-static motor model" in text[first - 1]
    else:
        assert gains in other and "motor = 'inductive'" in other
        assert gains not in text[first]
