"""The dynamic plant: parameters, rigid-body identities, motors, numpy against CasADi."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from qpguide import ModelError, OptionError, load_robot
from qpguide.robot.dynamics import (
    body_coriolis,
    body_dynamics,
    casadi_dynamics,
    casadi_plant_step,
    dynamic_model,
    joint_space_matrices,
    plant_substeps,
    rigid_body_dynamics,
    traction,
)
from qpguide.robot.dynparams import (
    GRAVITY,
    DynamicsParams,
    MotorParams,
    WheelDynamics,
)
from qpguide.robot.loader import parse_robot
from qpguide.robot.model import Robot, Wheel
from qpguide.robot.motor import quasi_static_current
from qpguide.schema import read_toml
from tests.reference_dynamics import (
    joint_space_dynamics,
    kinetic_energy,
    motor_dynamics,
    stall_current,
    voltage_for_torque,
)

MODELS = Path(__file__).resolve().parents[1] / "models"


def params_for(n: int, *, com: tuple[float, float] = (0.0, 0.0), friction: bool = True,
               inductance: float = 0.119e-3, supply: float = 24.0,
               current_limit: float = 10.0, com_height: float = 0.12) -> DynamicsParams:
    ones = np.ones(n)
    f = 1.0 if friction else 0.0
    return DynamicsParams(
        mass=8.0, yaw_inertia=0.25, com_offset=np.array(com), com_height=com_height, mu=0.6,
        wheel=WheelDynamics(2.5e-4 * ones, 2e-3 * f * ones, 0.04 * f * ones),
        motor=MotorParams(gear_ratio=8 * ones, gear_efficiency=0.85 * ones,
                          torque_constant=0.0302 * ones, back_emf_constant=0.0302 * ones,
                          resistance=0.611 * ones, inductance=inductance * ones,
                          rotor_inertia=6.79e-6 * ones, supply_voltage=supply * ones,
                          current_limit=current_limit * ones),
    )


def ring_robot(n: int, radius: float = 0.25, **kw: object) -> Robot:
    wheels = [Wheel((radius * math.cos(a), radius * math.sin(a)), math.degrees(a), 0.0, 0.05,
                    8.7) for a in np.linspace(0, 2 * math.pi, n, endpoint=False) + 0.3]
    return Robot.from_wheels(f"ring{n}", wheels, dynamics=params_for(n, **kw))


@st.composite
def random_robots(draw: st.DrawFn) -> Robot:
    n = draw(st.integers(3, 6))
    base = draw(st.floats(0, 2 * math.pi))
    wheels = []
    for h in range(n):
        ang = base + 2 * math.pi * h / n + draw(st.floats(-0.3, 0.3))
        r = draw(st.floats(0.15, 0.4))
        hub = math.degrees(ang) + draw(st.floats(-40, 40))
        wheels.append(Wheel((r * math.cos(ang), r * math.sin(ang)),
                            (hub + 180.0) % 360.0 - 180.0,  # within the model files' range
                            draw(st.sampled_from([0.0, 45.0, -45.0, 30.0])),
                            draw(st.floats(0.03, 0.08)), 10.0))
    com = (draw(st.floats(-0.05, 0.05)), draw(st.floats(-0.05, 0.05)))
    p = params_for(n, com=com)
    p = replace(p, mass=draw(st.floats(2.0, 40.0)), yaw_inertia=draw(st.floats(0.05, 2.0)))
    return Robot.from_wheels("random", wheels, dynamics=p)


def _model_or_skip(robot: Robot) -> object:
    try:
        return dynamic_model(robot)
    except ModelError:  # centre of mass outside an unlucky support polygon
        return None


# --- parameters -------------------------------------------------------------------------

def test_volksbot_parameters_parse() -> None:
    robot = load_robot(MODELS / "volksbot.toml")
    p = robot.require_dynamics()
    assert p.mass == 8.0 and p.n_wheels == 3
    np.testing.assert_allclose(p.motor.gear_ratio, 8.0)
    np.testing.assert_allclose(p.wheel_inertia, 2.5e-4 + 64 * 6.79e-6)
    # The paper's inconsistency, stated in the file: 8.7 rad/s is under a tenth of no-load.
    assert np.all(robot.qdot_max / p.motor.no_load_wheel_speed < 0.1)


def _volksbot_data() -> dict:
    return read_toml(MODELS / "volksbot.toml", ModelError)


def test_unknown_key_names_file_and_field() -> None:
    data = _volksbot_data()
    data["dynamics"]["motor"]["gear_ratoi"] = 8.0
    with pytest.raises(ModelError, match=r"v\.toml: field 'dynamics\.motor\.gear_ratoi'"):
        parse_robot(data, "v.toml")


def test_per_wheel_array_and_wrong_length() -> None:
    data = _volksbot_data()
    data["dynamics"]["wheel"]["viscous_friction"] = [1e-3, 2e-3, 3e-3]
    r = parse_robot(data, "v.toml")
    np.testing.assert_allclose(r.require_dynamics().wheel.viscous_friction, [1e-3, 2e-3, 3e-3])
    data["dynamics"]["wheel"]["viscous_friction"] = [1e-3, 2e-3]
    with pytest.raises(ModelError, match="dynamics.wheel.viscous_friction.*3 numbers"):
        parse_robot(data, "v.toml")


@pytest.mark.parametrize("key,value,match", [
    ("mass", -1.0, "dynamics.mass.*> 0"),
    ("mu", "high", "dynamics.mu.*number"),
])
def test_bad_values_are_refused(key: str, value: object, match: str) -> None:
    data = _volksbot_data()
    data["dynamics"][key] = value
    with pytest.raises(ModelError, match=match):
        parse_robot(data, "v.toml")


def test_efficiency_above_one_is_refused() -> None:
    data = _volksbot_data()
    data["dynamics"]["motor"]["gear_efficiency"] = 1.2
    with pytest.raises(ModelError, match=r"gear_efficiency.*outside 0\.01\.\.1"):
        parse_robot(data, "v.toml")


def test_dynamics_optional_but_required_by_dynamic_studies() -> None:
    data = _volksbot_data()
    del data["dynamics"]
    robot = parse_robot(data, "k.toml")
    assert robot.dynamics is None
    with pytest.raises(ModelError, match=r"k\.toml.*no \[dynamics\] section"):
        robot.require_dynamics()
    with pytest.raises(ModelError, match="no \\[dynamics\\]"):
        dynamic_model(robot)


def test_parameters_built_in_code_are_validated() -> None:
    p = params_for(3)
    with pytest.raises(ModelError, match="dynamics.mass"):
        replace(p, mass=0.0)
    with pytest.raises(ModelError, match="dynamics.motor.resistance"):
        replace(p, motor=replace(p.motor, resistance=np.array([0.6, 0.0, 0.6])))
    with pytest.raises(ModelError, match="dynamics.wheel.viscous_friction.*3 numbers"):
        replace(p, wheel=replace(p.wheel, viscous_friction=np.ones(2)))
    robot = ring_robot(4)
    with pytest.raises(ModelError, match="3 wheels"):
        dynamic_model(robot, p)


def test_com_outside_support_polygon_is_refused() -> None:
    robot = ring_robot(3, com=(0.3, 0.0))
    with pytest.raises(ModelError, match="com_offset"):
        dynamic_model(robot)


def test_inductive_model_needs_inductance() -> None:
    robot = ring_robot(3, inductance=0.0)
    assert dynamic_model(robot).motor_model == "quasi_static"
    with pytest.raises(ModelError, match="inductance"):
        dynamic_model(robot, motor_model="inductive")


# --- structure of the equations ---------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(random_robots(), st.floats(-5, 5))
def test_coriolis_skew_and_inertia_positive_definite(robot: Robot, w: float) -> None:
    model = _model_or_skip(robot)
    if model is None:
        return
    inertia, C = joint_space_matrices(model, w)
    np.testing.assert_allclose(inertia, inertia.T, atol=1e-14)
    assert np.linalg.eigvalsh(inertia).min() > 0
    scale = max(1.0, float(np.abs(C).max()))
    np.testing.assert_allclose(C + C.T, 0.0, atol=1e-12 * scale)
    Cb = body_coriolis(model, w)
    np.testing.assert_allclose(Cb + Cb.T, 0.0, atol=1e-12 * scale)
    # Cb xi from the generic equations is the same matrix.
    xi = np.array([0.3, -0.2, w])
    x = np.concatenate([[0.0, 0.0, 0.0], xi])
    xidot = rigid_body_dynamics(0.0, x, np.zeros(robot.n_wheels), model)[3:]
    qd = model.J @ xi
    from qpguide.robot.dynamics import friction_torque

    expected = model.M_total_inv @ (-model.J.T @ friction_torque(qd, model) - Cb @ xi)
    np.testing.assert_allclose(xidot, expected, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(random_robots())
def test_joint_space_inertia_is_body_inertia(robot: Robot) -> None:
    model = _model_or_skip(robot)
    if model is None:
        return
    inertia, _ = joint_space_matrices(model, 0.0)
    J = model.J
    # Rounding of J+ J = 1 grows with cond(J)^2 (random layouts reach cond ~ 10^2..10^3),
    # and the small off-diagonal entries of M_total only see it as an absolute error.
    tol = 1e-14 * np.linalg.cond(J) ** 2 * float(np.abs(model.M_total).max())
    np.testing.assert_allclose(J.T @ inertia @ J, model.M_total, rtol=1e-10, atol=tol)


@pytest.mark.parametrize("n,com", [(3, (0.0, 0.0)), (3, (0.04, -0.03)), (4, (0.03, 0.02))])
def test_kinetic_energy_conserved_without_torque_and_friction(n: int,
                                                              com: tuple[float, float]) -> None:
    robot = ring_robot(n, com=com, friction=False)
    model = dynamic_model(robot)
    x = np.array([0.1, -0.2, 0.3, 0.4, -0.3, 1.5])
    tau = np.zeros(n)
    e0 = kinetic_energy(model, x[3:])
    h = 1e-3

    def f(y: np.ndarray) -> np.ndarray:
        return rigid_body_dynamics(0.0, y, tau, model)

    for _ in range(10000):  # 10 s, classical RK4
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(kinetic_energy(model, x[3:]) - e0) / e0 < 1e-6
    # The twist did change: the Coriolis term rotates the body-frame velocity.
    assert abs(x[3] - 0.4) > 0.1


def test_offset_reference_point_is_the_same_physical_robot() -> None:
    """volksbot and volksbot_offset (c moved 0.10 m, com_offset -0.10 m): one rigid body.

    Under the same wheel torques (and the friction of the same wheel speeds) the
    centre of mass, the heading and the yaw rate must coincide. Fails if a sign
    of an offset term in Cb(w) or Mb is wrong.
    """
    base = dynamic_model(load_robot(MODELS / "volksbot.toml"))
    off = dynamic_model(load_robot(MODELS / "volksbot_offset.toml"))
    d = np.array([-0.10, 0.0])  # centre of mass from c in the offset model
    np.testing.assert_allclose(off.params.com_offset, d)  # the file describes the same robot
    np.testing.assert_allclose(base.params.com_offset, 0.0)
    assert np.allclose(np.array([w.position for w in off.robot.wheels]) - d,
                       [w.position for w in base.robot.wheels], atol=1e-9)

    def rot(phi: float) -> np.ndarray:
        return np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])

    def torques(t: float) -> np.ndarray:
        return np.array([0.4 * math.sin(3 * t), -0.3 + 0.2 * t, 0.5 * math.cos(2 * t + 1)])

    # The same physical state: com = c of the volksbot; c' = com - R(phi) d.
    phi0, v0, w0 = 0.7, np.array([0.3, -0.2]), 1.2
    x_base = np.r_[0.1, -0.2, phi0, v0, w0]
    c_off = x_base[:2] - rot(phi0) @ d
    r = -d  # c' - com in body axes
    v_off = v0 + w0 * np.array([-r[1], r[0]])  # v_c' = v_com + w x (c' - com)
    x_off = np.r_[c_off, phi0, v_off, w0]
    kw = {"rtol": 1e-12, "atol": 1e-13, "method": "DOP853", "dense_output": True}
    sb = solve_ivp(lambda t, x: rigid_body_dynamics(t, x, torques(t), base), (0, 3.0), x_base, **kw)
    so = solve_ivp(lambda t, x: rigid_body_dynamics(t, x, torques(t), off), (0, 3.0), x_off, **kw)
    moved = 0.0
    for t in np.linspace(0, 3.0, 31):
        xb, xo = sb.sol(t), so.sol(t)
        com_off = xo[:2] + rot(xo[2]) @ d
        np.testing.assert_allclose(com_off, xb[:2], atol=1e-9)
        np.testing.assert_allclose(xo[2], xb[2], atol=1e-9)
        np.testing.assert_allclose(xo[5], xb[5], atol=1e-9)
        np.testing.assert_allclose(off.J @ xo[3:6], base.J @ xb[3:6], atol=1e-9)  # wheels
        moved = max(moved, abs(xb[5] - w0), float(np.linalg.norm(xb[3:5] - v0)))
    assert moved > 0.5  # the torques did act


def test_normal_loads_balance_moments_under_acceleration() -> None:
    """``sum N_h = m g`` and ``sum N_h (b_h - d) = -h m a`` (moments about the centre of mass).

    Derived here from the chassis' motion: ``a`` is the body-frame acceleration
    of the centre of mass, ``vdot + wdot x d + w x (v + w x d)`` (plus the
    frame rotation of ``v``), computed from the plant's twist rate. Accelerating
    forwards unloads the wheels ahead of the centre of mass.
    """
    robot = load_robot(MODELS / "volksbot_offset.toml")
    model = dynamic_model(robot)
    m, h = model.params.mass, model.params.com_height
    d = model.params.com_offset
    b = np.array([w.position for w in robot.wheels])
    x = np.zeros(model.n_states)
    x[3:6] = (0.3, -0.1, 0.8)
    x[6:] = (4.0, -3.0, 6.0)
    tr = traction(0.0, x, np.zeros(3), model)
    vx, vy, w = x[3:6]
    dvx, dvy, dw = body_dynamics(0.0, x, np.zeros(3), model)[3:6]
    # Velocity of the centre of mass in body axes, and its inertial rate in body axes.
    vc = np.array([vx - w * d[1], vy + w * d[0]])
    a = np.array([dvx - dw * d[1], dvy + dw * d[0]]) + w * np.array([-vc[1], vc[0]])
    assert np.linalg.norm(a) > 1.0  # a real acceleration
    np.testing.assert_allclose(tr.normal_load.sum(), m * GRAVITY, rtol=1e-12)
    np.testing.assert_allclose(tr.normal_load @ (b - d), -h * m * a, rtol=1e-10, atol=1e-10)
    # Sign, plainly: a forward push unloads the front wheel (b_x > d_x) below its static load.
    ahead = (b[:, 0] - d[0]) > 0.05
    fwd = np.zeros(model.n_states)
    fwd[6:] = np.linalg.solve(model.params.motor.torque_gain[:, None] * np.eye(3),
                              model.J @ np.array([1.0, 0.0, 0.0]))
    trf = traction(0.0, fwd, np.zeros(3), model)
    assert body_dynamics(0.0, fwd, np.zeros(3), model)[3] > 0
    assert np.all(trf.normal_load[ahead] < model.load_static[ahead])


@pytest.mark.parametrize("n,motor", [(3, "inductive"), (3, "quasi_static"), (4, "inductive"),
                                     (5, "quasi_static")])
def test_casadi_equals_numpy(n: int, motor: str) -> None:
    robot = ring_robot(n, com=(0.02, -0.01))
    model = dynamic_model(robot, motor_model=motor)
    f = casadi_dynamics(model)
    rng = np.random.default_rng(n)
    for _ in range(20):
        x = rng.normal(size=model.n_states) * np.r_[1, 1, 3, 0.5, 0.5, 2, 5 * np.ones(
            model.n_states - 6)]
        u = rng.normal(size=n) * 20  # includes voltages beyond the supply
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), body_dynamics(0, x, u, model),
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n,motor,duration", [(3, "quasi_static", 2.0), (4, "quasi_static", 2.0),
                                              (3, "inductive", 0.05), (4, "inductive", 0.05)])
def test_joint_space_and_body_space_simulations_agree(n: int, motor: str,
                                                       duration: float) -> None:
    robot = ring_robot(n, com=(0.03, 0.01))
    model = dynamic_model(robot, motor_model=motor)
    n_i = 0 if model.quasi_static else n

    def volts(t: float) -> np.ndarray:
        return 6.0 * np.sin(2.0 * t + np.arange(n)) + 1.0 + 20 * t

    xb0 = np.zeros(model.n_states)
    xb0[:3] = (0.2, -0.1, 0.4)
    xb0[3:6] = (0.3, -0.2, 0.8)
    xj0 = np.zeros(3 + n + n_i)
    xj0[:3] = xb0[:3]
    xj0[3:3 + n] = model.J @ xb0[3:6]
    kw = {"rtol": 1e-11, "atol": 1e-12, "method": "DOP853"}
    span = (0.0, duration)
    sb = solve_ivp(lambda t, x: body_dynamics(t, x, volts(t), model), span, xb0, **kw)
    sj = solve_ivp(lambda t, x: joint_space_dynamics(t, x, volts(t), model), span, xj0, **kw)
    xb, xj = sb.y[:, -1], sj.y[:, -1]
    np.testing.assert_allclose(xj[:3], xb[:3], atol=1e-8)
    np.testing.assert_allclose(xj[3:3 + n], model.J @ xb[3:6], atol=1e-7)
    np.testing.assert_allclose(xj[3 + n:], xb[6:], atol=1e-6)
    assert np.abs(model.J @ (xb[3:6] - xb0[3:6])).max() > 1e-2  # the dynamics acted


def test_plant_step_matches_accurate_integration() -> None:
    robot = load_robot(MODELS / "volksbot.toml")
    for motor in ("inductive", "quasi_static"):
        model = dynamic_model(robot, motor_model=motor)
        step = casadi_plant_step(model, 1e-3)
        x = np.zeros(model.n_states)
        x[3:6] = (0.2, -0.1, 0.5)
        u = np.array([3.0, -2.0, 5.0])
        ref = solve_ivp(lambda t, y, u=u, model=model: body_dynamics(t, y, u, model), (0, 1e-3), x,
                        rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
        xn, aux, peak = (np.asarray(v).ravel() for v in step(x, u, np.zeros(3)))
        scale = np.maximum(np.abs(ref), 1e-3)
        assert np.max(np.abs(xn - ref) / scale) < 1e-4
        np.testing.assert_allclose(aux[:3], model.J @ xn[3:6], atol=1e-12)
        r0 = traction(0.0, x, u, model).ratio
        r1 = traction(0.0, xn, u, model).ratio
        np.testing.assert_allclose(peak, np.maximum(r0, r1), rtol=1e-12)
        big = np.full(3, 7.0)  # the running maximum keeps a larger earlier peak
        np.testing.assert_allclose(np.asarray(step(x, u, big)[2]).ravel(), big)
    # The step is suited to the electrical time constant: h <= L / (2 R).
    m = dynamic_model(robot)
    assert 1e-3 / plant_substeps(m, 1e-3) <= 0.5 * 0.119e-3 / 0.611


def test_plant_step_refuses_a_fractional_substep_count() -> None:
    model = dynamic_model(load_robot(MODELS / "volksbot.toml"))
    for bad in (2.5, 0, True):
        with pytest.raises(OptionError, match="substeps: must be an integer >= 1"):
            casadi_plant_step(model, 1e-3, bad)  # type: ignore[arg-type]


# --- motor --------------------------------------------------------------------------------

def test_stalled_motor_draws_u_over_R() -> None:
    p = params_for(3, current_limit=1e3).motor
    u = np.array([1.0, -2.5, 4.0])
    np.testing.assert_allclose(stall_current(u, p), u / 0.611, rtol=1e-14)
    np.testing.assert_allclose(quasi_static_current(u, np.zeros(3), p), u / 0.611)
    # Inductive motor: i -> u / R with time constant L / R.
    tau_e = 0.119e-3 / 0.611
    sol = solve_ivp(lambda t, i: motor_dynamics(t, i, np.r_[u, np.zeros(3)], p),
                    (0, 20 * tau_e), np.zeros(3), rtol=1e-10, atol=1e-12,
                    t_eval=[tau_e, 20 * tau_e])
    np.testing.assert_allclose(sol.y[:, 0], u / 0.611 * (1 - math.exp(-1)), rtol=1e-6)
    np.testing.assert_allclose(sol.y[:, 1], u / 0.611, rtol=1e-6)
    # The driver's limit and the supply clip.
    lim = params_for(3, current_limit=2.0).motor
    np.testing.assert_allclose(stall_current(np.array([24.0, -24.0, 0.5]), lim),
                               [2.0, -2.0, 0.5 / 0.611])
    np.testing.assert_allclose(stall_current(np.array([100.0, 0, 0]), p)[0], 24.0 / 0.611)


@pytest.mark.parametrize("motor", ["quasi_static", "inductive"])
def test_stalled_motor_in_the_plant_draws_u_over_R_and_gives_its_torque(motor: str) -> None:
    """At rest (qdot = 0) the plant's currents are u / R and its torques eta G kt u / R.

    Torques are read back from the chassis acceleration the plant computes
    (``tau = J^-T M_total xidot`` at rest, N = 3), independently of the motor code.
    """
    robot = load_robot(MODELS / "volksbot.toml")
    model = dynamic_model(robot, motor_model=motor)
    R, L, eta, G, kt = 0.611, 0.119e-3, 0.85, 8.0, 0.0302
    u = np.array([2.0, -1.0, 0.5])
    x = np.zeros(model.n_states)
    if motor == "inductive":
        x[6:] = u / R
        np.testing.assert_allclose(body_dynamics(0.0, x, u, model)[6:], 0.0, atol=1e-9)
        x0 = np.zeros(model.n_states)  # from zero current it rises towards u / R
        np.testing.assert_allclose(body_dynamics(0.0, x0, u, model)[6:], u / L, rtol=1e-12)
    xdot = body_dynamics(0.0, x, u, model)
    tau = np.linalg.solve(model.J.T, model.M_total @ xdot[3:6])
    np.testing.assert_allclose(tau, eta * G * kt * u / R, rtol=1e-12)
    # Through the simulator's integrator, on a locked chassis (so qdot stays ~0), with
    # the supply (-30 V -> -24 V) and the driver (39 A -> 10 A) clipping: steady state.
    # Locked: the twist's inertia a billion times the robot's (beyond any plausible robot,
    # so the derived model is scaled rather than the parameters).
    free = dynamic_model(robot, motor_model=motor)
    locked = replace(free, M_total=free.M_total * 1e9, M_total_inv=free.M_total_inv * 1e-9)
    step = casadi_plant_step(locked, 1e-3)
    ub = np.array([24.0, -30.0, 3.0])
    xs = np.zeros(locked.n_states)
    for _ in range(20):  # 20 ms: a hundred electrical time constants
        xs, aux, _ = (np.asarray(v).ravel() for v in step(xs, ub, np.zeros(3)))
    assert np.abs(aux[:3]).max() < 1e-6  # stalled
    i_expected = np.array([10.0, -10.0, 3.0 / R])
    np.testing.assert_allclose(aux[3:6], i_expected, rtol=1e-6)
    np.testing.assert_allclose(aux[6:9], eta * G * kt * i_expected, rtol=1e-6)


# --- traction -----------------------------------------------------------------------------

def test_traction_loads_and_forces() -> None:
    robot = load_robot(MODELS / "volksbot.toml")
    model = dynamic_model(robot)
    m = model.params.mass
    at_rest = traction(0.0, np.zeros(model.n_states), np.zeros(3), model)
    np.testing.assert_allclose(at_rest.normal_load, m * GRAVITY / 3)
    np.testing.assert_allclose(at_rest.ratio, 0.0, atol=1e-12)
    # Currents into a moving robot: ground forces add up to m a_com, loads to m g.
    x = np.zeros(model.n_states)
    x[3:6] = (0.3, 0.1, 0.0)
    x[6:] = (4.0, -3.0, 1.0)
    tr = traction(0.0, x, np.zeros(3), model)
    np.testing.assert_allclose(tr.normal_load.sum(), m * GRAVITY)
    xidot = body_dynamics(0.0, x, np.zeros(3), model)[3:6]
    a = xidot[:2]  # w = 0 and d = 0: a_com = vdot
    assert np.all(tr.force > 0)
    # Net force = m a (Newton for the whole robot).
    from qpguide.robot.dynamics import friction_torque

    v = model.params.motor.torque_gain * x[6:] - friction_torque(model.J @ x[3:6], model) \
        - model.Iw * (model.J @ xidot)
    np.testing.assert_allclose(model.J[:, :2].T @ v, m * a, rtol=1e-10)
    np.testing.assert_allclose(np.abs(v) * model.force_per_torque, tr.force, rtol=1e-12)
    np.testing.assert_allclose(tr.ratio, tr.force / (0.6 * tr.normal_load))


def test_compiled_plant_step_equals_the_virtual_machine() -> None:
    model = dynamic_model(load_robot(MODELS / "volksbot.toml"), motor_model="inductive")
    try:
        fast = casadi_plant_step(model, 1e-3, compiled=True)
    except RuntimeError as exc:  # no C compiler on this machine
        pytest.skip(f"no working C compiler: {exc}")
    slow = casadi_plant_step(model, 1e-3)
    x = np.r_[0.1, 0.2, 0.3, 0.2, -0.1, 0.5, 1.0, -2.0, 3.0]
    u = np.array([3.0, -2.0, 5.0])
    for a, b in zip(fast(x, u, np.zeros(3)), slow(x, u, np.zeros(3)), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("motor", ["quasi_static", "inductive"])
def test_nan_voltage_propagates_in_both_backends(motor: str) -> None:
    """CasADi's fmin/fmax would turn a NaN voltage into -Vmax; the clip keeps NaN."""
    model = dynamic_model(load_robot(MODELS / "volksbot.toml"), motor_model=motor)
    x = np.zeros(model.n_states)
    x[3:6] = (0.2, 0.0, 0.1)
    u = np.array([math.nan, 1.0, 2.0])
    ref = body_dynamics(0.0, x, u, model)
    got = np.asarray(casadi_dynamics(model)(x, u)).ravel()
    # Quasi-static: the current, so the twist rate; inductive: wheel 0's di/dt.
    assert np.isnan(ref[3:6] if motor == "quasi_static" else ref[6]).all()
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    # After one period of the generated integrator the twist is NaN in both models
    # (inductive: through the current, which the driver clip must not turn into -imax).
    xn = np.asarray(casadi_plant_step(model, 1e-3)(x, u, np.zeros(3))[0]).ravel()
    assert np.isnan(xn[3:6]).all()
    # inf is still a voltage beyond the supply: clipped to it, in both backends.
    big = np.array([math.inf, -math.inf, 2.0])
    np.testing.assert_allclose(np.asarray(casadi_dynamics(model)(x, big)).ravel(),
                               body_dynamics(0.0, x, np.array([24.0, -24.0, 2.0]), model),
                               rtol=1e-12, atol=1e-12)


def test_lifted_wheel_has_infinite_traction_ratio() -> None:
    """A normal load <= 0 is flagged by a ratio of inf, whatever the wheel's force.

    (Before, the load was floored at 1e-9 N, so a lifted wheel without force had
    ratio 0 and lift-off went unnoticed.)
    """
    robot = ring_robot(3, com_height=0.6)
    model = dynamic_model(robot, motor_model="quasi_static")
    # Full voltage from rest: the chassis accelerates hard; one side unloads.
    x = np.zeros(6)
    u = np.array([24.0, -24.0, 24.0])
    tr = traction(0.0, x, u, model)
    lifted = tr.normal_load <= 0
    assert lifted.any() and (~lifted).any()
    assert np.all(np.isinf(tr.ratio[lifted]))
    assert np.all(np.isfinite(tr.ratio[~lifted]))
    np.testing.assert_allclose(tr.ratio[~lifted],
                               tr.force[~lifted] / (0.6 * tr.normal_load[~lifted]))
    # The generated step reports the same, also for a lifted wheel without force.
    step = casadi_plant_step(model, 1e-3)
    peak = np.asarray(step(x, u, np.zeros(3))[2]).ravel()
    assert np.all(np.isinf(peak[lifted]))
    assert np.all(np.isfinite(peak[~lifted]))


def test_substeps_use_the_modes_a_rigid_chassis_can_move() -> None:
    """N > 3: the fastest mechanical rate from the pencil (J' I J, J' J), not from I.

    ``I`` of the range-space form has eigenvalues ``Iw`` on ``null(J')``, which no
    rigid chassis can move; they would ask for needlessly small steps.
    """
    robot = load_robot(MODELS / "omni4.toml")
    model = dynamic_model(robot, motor_model="quasi_static")
    p, mp = model.params, model.params.motor
    damping = (mp.torque_gain * mp.emf_gain / mp.resistance + p.wheel.viscous_friction
               + p.wheel.coulomb_friction / p.coulomb_speed)
    J = model.J
    from scipy.linalg import eigh

    lam_modes = eigh(J.T @ joint_space_matrices(model, 0.0)[0] @ J, J.T @ J,
                     eigvals_only=True).min()
    lam_all = np.linalg.eigvalsh(joint_space_matrices(model, 0.0)[0]).min()
    assert lam_all < 0.9 * lam_modes  # the spurious null-space modes look slower
    period = 0.01
    n = plant_substeps(model, period)
    assert n == math.ceil(period * damping.max() / lam_modes)
    assert n < math.ceil(period * damping.max() / lam_all)
    # Still a safe step for the exact fastest rate of the linearised mechanics.
    rate = eigh(J.T @ np.diag(damping) @ J, model.M_total, eigvals_only=True).max()
    assert rate * period / n <= 1.0 + 1e-12
    # N = 3 unchanged: the pencil's eigenvalues are those of I.
    vb = dynamic_model(load_robot(MODELS / "volksbot.toml"), motor_model="quasi_static")
    Iv = joint_space_matrices(vb, 0.0)[0]
    np.testing.assert_allclose(eigh(vb.M_total, vb.J.T @ vb.J, eigvals_only=True),
                               np.linalg.eigvalsh(Iv), rtol=1e-10)


def test_voltage_for_torque_inverts_the_quasi_static_motor() -> None:
    p = params_for(3).motor
    qd = np.array([3.0, -2.0, 100.0])
    tau = np.array([0.5, -0.3, 0.1])
    u, i = voltage_for_torque(tau, qd, p)
    np.testing.assert_allclose(i, tau / (0.85 * 8 * 0.0302))
    np.testing.assert_allclose(u[:2], 0.611 * i[:2] + 0.0302 * 8 * qd[:2])
    assert u[2] == 24.0  # 24.2 V of back-EMF: beyond the supply
    # Where neither limit binds, the quasi-static motor gives the torque back exactly.
    np.testing.assert_allclose(quasi_static_current(u[:2], qd[:2],
                                                    params_for(2).motor), i[:2], rtol=1e-12)
    u2, i2 = voltage_for_torque(np.array([10.0, -10.0, math.nan]), np.zeros(3), p)
    np.testing.assert_allclose(i2[:2], [10.0, -10.0])  # the driver limit
    assert math.isnan(i2[2]) and math.isnan(u2[2])  # NaN is not clipped into a number
