"""The contact-physics plant on MuJoCo (real MuJoCo, nothing mocked)."""

from __future__ import annotations

import dataclasses
import gc
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

import qpguide
from qpguide import ModelError, make_controller, make_plant, simulate
from qpguide.guidance.base import GuidanceLaw
from qpguide.lowlevel import LowLevelController
from qpguide.references import Reference, circle, constant_pose
from qpguide.robot.contact import ContactParams
from qpguide.robot.dynamics import dynamic_model
from qpguide.robot.dynparams import GRAVITY
from qpguide.robot.loader import parse_robot
from qpguide.schema import read_toml
from qpguide.sim.plants.mujoco_ import SLIPPING_RATIO, step_record, work_views
from qpguide.sim.plants.mujoco_model import build_model
from tests.factories import MODELS, PAPER_POSE0, paper_reference, volksbot, youbot


class Constant(GuidanceLaw):
    """Holds one wheel-speed command (from ``t_on`` to ``t_off``, zero otherwise)."""

    name = "constant"

    def __init__(self, robot: qpguide.Robot, qdot: Any, t_off: float = math.inf) -> None:
        super().__init__(robot)
        self.q = np.asarray(qdot, dtype=float)
        self.t_off = t_off

    def command(self, t: float, pose: Any, reference: Reference) -> np.ndarray:
        return self.q if t < self.t_off else np.zeros_like(self.q)


def with_contact(name: str, **contact: Any) -> qpguide.Robot:
    data = read_toml(MODELS / f"{name}.toml", ModelError)
    data["contact"] = contact
    return parse_robot(data, str(MODELS / f"{name}.toml"))


def user_robot(folder: Path, xml: str, name: str = "mine.xml") -> qpguide.Robot:
    """The Volksbot on a user's MJCF file ``xml`` (the generated model's joint names)."""
    (folder / name).write_text(xml)
    data = read_toml(MODELS / "volksbot.toml", ModelError)
    data["contact"] = {"mjcf": name, "wheel_joints": ["wheel0", "wheel1", "wheel2"]}
    return parse_robot(data, str(folder / "volksbot.toml"))


def twist_error(robot: qpguide.Robot, xi: list[float]) -> float:
    """Relative error of the achieved twist against ``J^+ qdot`` at constant wheel speeds."""
    res = simulate(robot, Constant(robot, robot.J @ np.array(xi)), constant_pose(), (0, 0, 0),
                   3.0, 0.01, plant="mujoco", lowlevel="pid")
    half = res.t.size // 2
    twist, qdot = res.twist[half:].mean(axis=0), res.qdot[half:].mean(axis=0)
    assert res.signals["traction_ratio"][half:].max() < 0.5  # far below the traction limit
    pred = robot.J_pinv @ qdot
    return float(np.linalg.norm(twist - pred) / np.linalg.norm(pred))


@pytest.mark.parametrize("name", ["volksbot", "youbot", "omni4", "omni6", "robotino"])
def test_generated_model_has_the_inertias_of_the_model_file(name: str) -> None:
    robot = qpguide.load_robot(MODELS / f"{name}.toml")
    mm = build_model(robot)
    m = mm.model
    d = mujoco.MjData(m)
    d.qpos[:] = mm.settled
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    p = robot.require_dynamics()
    assert mujoco.mj_getTotalmass(m) == pytest.approx(p.mass, rel=1e-10)  # 12 digits in MJCF
    # Yaw inertia of the whole robot about its centre of mass, wheels locked.
    off = float(np.sum(p.com_offset ** 2))
    assert M[mm.free_dof + 5, mm.free_dof + 5] - p.mass * off == pytest.approx(p.yaw_inertia,
                                                                               rel=1e-9)
    spin = [M[j, j] - m.dof_armature[j] for j in mm.wheel_dofs]
    np.testing.assert_allclose(spin, p.wheel.spin_inertia, rtol=1e-9)
    np.testing.assert_allclose(m.dof_armature[mm.wheel_dofs], p.motor.reflected_inertia)
    com = d.subtree_com[mm.chassis_body]
    np.testing.assert_allclose(com[:2], p.com_offset, atol=1e-12)
    assert com[2] == pytest.approx(p.com_height, abs=2e-4)  # less the rollers' sinkage


def test_constant_wheel_speeds_give_the_kinematic_twist() -> None:
    """Volksbot within 0.5 %; the youBot's tilted rollers err by about (pi / n)^2 / 6."""
    vb = volksbot()
    directions = [[0.3, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 1.0], [0.2, 0.1, 0.5]]
    errors = [twist_error(vb, xi) for xi in directions]
    assert max(errors) < 5e-3  # measured: 0.10-0.13 %
    side = [0.0, 0.3, 0.0]
    e12 = twist_error(youbot(), side)
    e24 = twist_error(with_contact("youbot", rollers=24), side)
    assert 0.5 * (math.pi / 12) ** 2 / 6 < e12 < 2.0 * (math.pi / 12) ** 2 / 6  # 1.19 %
    assert e24 < e12 / 2.5  # 0.38 %: falls with the roller count


def test_mujoco_and_the_no_slip_plant_agree_below_the_traction_limit() -> None:
    robot = volksbot()
    ref = circle(1.0, 0.1, heading=0.0, heading_rate=0.1)
    s = ref(0.0)
    runs = {}
    for plant in ("dynamic", "mujoco"):
        c = make_controller("sigma", robot)
        runs[plant] = simulate(robot, c, ref, (s.r[0], s.r[1], s.phi), 10.0, plant=plant,
                               lowlevel="pid")
    a, b = runs["dynamic"], runs["mujoco"]
    assert a.meta["traction_peak"] < 0.5 and b.meta["traction_peak"] < 0.5
    rms = np.sqrt(np.mean((a.twist - b.twist) ** 2, axis=0))
    assert np.all(rms[:2] < 2e-3)  # [m/s] of 0.1 m/s; measured 1.0-1.1 mm/s
    assert rms[2] < 1e-2  # [rad/s] of 0.1 rad/s; measured 3.4 mrad/s
    assert np.abs(a.pose - b.pose).max() < 1e-3


def test_gross_slip_obeys_coulomb_over_a_step_and_the_no_slip_plant_does_not() -> None:
    """Computed torque asks for 0.45 m/s from rest at once: the wheels slip.

    MuJoCo's convex contact model makes sliding rollers chatter in the normal direction,
    so accelerations over one millisecond are impulsive; over a guidance step (10 ms) the
    chassis acceleration stays within mu g.
    """
    robot = volksbot()
    mu = robot.require_dynamics().mu
    law = Constant(robot, robot.J @ np.array([0.45, 0.0, 0.0]), t_off=0.5)
    res = simulate(robot, law, constant_pose(), (0, 0, 0), 0.6, 0.01, plant="mujoco",
                   lowlevel="computed_torque")
    assert res.signals["traction_ratio"][:5].max() >= 0.99  # gross slip at the start
    assert np.abs(res.signals["slip"]).max() > 0.1  # [m/s]
    accel = np.linalg.norm(np.diff(res.twist[:, :2], axis=0), axis=1) / 0.01
    assert accel.max() <= mu * GRAVITY * 1.02  # measured 0.93 mu g
    dyn = simulate(robot, law, constant_pose(), (0, 0, 0), 0.6, 0.01, plant="dynamic",
                   lowlevel="computed_torque")
    accel_dyn = np.linalg.norm(np.diff(dyn.twist[:, :2], axis=0), axis=1) / 0.01
    assert accel_dyn.max() > 1.2 * mu * GRAVITY  # the no-slip plant has no such limit
    assert dyn.meta["traction_peak"] > 1.0


def test_at_rest_the_chassis_keeps_its_height_and_place() -> None:
    robot = volksbot()
    res = simulate(robot, Constant(robot, np.zeros(3)), constant_pose(), (0.5, -0.2, 0.3), 2.0,
                   plant="mujoco")
    h = res.signals["height"]
    rest = float(build_model(robot).settled[2])
    assert np.abs(h - rest).max() < 1e-4
    assert np.abs(res.pose - res.pose[0]).max() < 1e-6
    np.testing.assert_allclose(res.signals["normal_force"].mean(axis=0),
                               robot.require_dynamics().mass * GRAVITY / 3, rtol=1e-3)


def test_the_same_inputs_give_bit_identical_results() -> None:
    robot = volksbot()
    out = []
    for _ in range(2):
        c = make_controller("exact", robot)
        out.append(simulate(robot, c, paper_reference(), PAPER_POSE0, 1.0, plant="mujoco",
                            lowlevel="pid", feedback="odometry+camera", camera_noise=(1e-3, 1e-3),
                            pose_noise=(1e-3, 1e-3), seed=7))
    a, b = out
    for key in ("pose", "twist", "qdot", "qdot_cmd"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key])


class _FullVoltage(LowLevelController):
    """A user-supplied loop that always asks far beyond the supply."""

    name = "full"

    def __init__(self, model: Any, period: float, volts: float) -> None:
        super().__init__(model, period)
        self.volts = volts

    def reset(self) -> None:
        pass

    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        return [self.volts] * len(qdot)


def test_finite_voltages_whose_sum_overflows_are_clipped_to_the_supply() -> None:
    """Three voltages of 1e308 sum to inf but are finite: the supply clips them, as it
    clips 1e3 V, and the run must be the same."""
    robot = volksbot()
    model = dynamic_model(robot, motor_model="quasi_static")
    runs = [simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0,
                     0.1, plant="mujoco", lowlevel=_FullVoltage(model, 1e-3, v))
            for v in (1e3, 1e308)]
    for key in ("pose", "twist", "qdot"):
        np.testing.assert_array_equal(getattr(runs[0], key), getattr(runs[1], key))
    np.testing.assert_array_equal(runs[0].signals["current"], runs[1].signals["current"])
    assert np.abs(runs[0].qdot).max() > 0.1  # the wheels did turn


@pytest.mark.parametrize("name", ["sigma", "exact", "lexqp", "scale", "clip"])
def test_every_law_runs_where_wheels_slip_and_respects_its_limit(name: str) -> None:
    robot = volksbot()
    c = make_controller(name, robot)
    res = simulate(robot, c, paper_reference(), PAPER_POSE0, 1.0, plant="mujoco",
                   lowlevel="computed_torque")
    assert np.all(np.abs(res.qdot_cmd) <= robot.qdot_max)
    assert np.all(np.isfinite(res.pose))
    assert res.meta["plant"] == "mujoco" and res.signals["slip"].shape == (100, 3)
    # The wheels do slip here: a plant without slip fails this test.
    assert res.meta["traction_peak"] >= SLIPPING_RATIO and res.meta["traction_exceeded"]
    assert res.signals["traction_ratio"].max() <= 1.0 + 1e-6  # Coulomb caps it
    assert np.abs(res.signals["slip"]).max() > 0.1  # [m/s]; measured 0.32-0.43
    assert res.meta["slip_rms"] > 0.01  # [m/s]; measured 0.03-0.07


def test_odometry_drifts_under_slip_and_the_camera_corrects_it() -> None:
    robot = volksbot()
    kw: dict[str, Any] = {"plant": "mujoco", "lowlevel": "computed_torque"}
    truth = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0,
                     3.0, **kw)
    odo = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0,
                   3.0, feedback="odometry", **kw)
    cam = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0,
                   3.0, feedback="odometry+camera", camera_rate=30.0, camera_delay=0.03, **kw)
    np.testing.assert_array_equal(truth.signals["pose_measured"], truth.pose[:-1])
    drift = np.hypot(*(odo.signals["pose_measured"] - odo.pose[:-1])[:, :2].T)
    fixed = np.hypot(*(cam.signals["pose_measured"] - cam.pose[:-1])[:, :2].T)
    assert drift[-1] > 5e-3  # slip at the start puts the dead reckoning off [m]
    assert fixed[-50:].max() < drift[-50:].min() / 3
    assert cam.meta["camera_fixes"] == pytest.approx(3.0 * 30.0, abs=2)


def test_bad_contact_sections_and_models_are_refused(tmp_path: Path) -> None:
    for contact, match in (({"rolers": 12}, "contact.rolers"),
                           ({"rollers": 2}, "contact.rollers.*>= 3"),
                           ({"timestep": 0.1}, "contact.timestep"),
                           ({"time_constant": 0.001}, "contact.time_constant"),
                           ({"impedance": [0.9, 1.2, 0.001]}, r"contact.impedance\[1\]"),
                           ({"wheel_joints": ["a", "b", "c"]}, "only with 'mjcf'")):
        with pytest.raises(ModelError, match=match):
            with_contact("volksbot", **contact)
    kinematic = qpguide.Robot.from_wheels("k", volksbot().wheels, source="k.toml")
    with pytest.raises(ModelError, match=r"k\.toml.*no \[dynamics\]"):
        make_plant("mujoco", kinematic)
    # A user's own MJCF: the generated one, saved with other joint names.
    xml = build_model(volksbot()).xml
    for h in range(3):
        xml = xml.replace(f'name="wheel{h}" type="hinge"', f'name="axle_{h}" type="hinge"')
    (tmp_path / "mine.xml").write_text(xml)
    data = read_toml(MODELS / "volksbot.toml", ModelError)
    data["contact"] = {"mjcf": "mine.xml", "wheel_joints": ["axle_0", "axle_1", "wrong"]}
    source = str(tmp_path / "volksbot.toml")
    with pytest.raises(ModelError, match=r"contact.wheel_joints\[2\].*no joint 'wrong'"):
        make_plant("mujoco", parse_robot(data, source))
    data["contact"]["wheel_joints"] = ["axle_0", "axle_1", "axle_2"]
    mine = parse_robot(data, source)
    res = simulate(mine, make_controller("sigma", mine), paper_reference(), PAPER_POSE0, 0.3,
                   plant="mujoco")
    gen = simulate(volksbot(), make_controller("sigma", volksbot()), paper_reference(),
                   PAPER_POSE0, 0.3, plant="mujoco")
    np.testing.assert_allclose(res.pose, gen.pose, atol=1e-12)
    assert res.meta["mujoco_model"].endswith("mine.xml")


def test_an_unstable_state_stops_the_run_with_a_clear_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    robot = volksbot()
    plant = make_plant("mujoco", robot)
    run = plant.start((0.0, 0.0, 0.0), 0.01, 3)
    run.d.qvel[0] = math.nan  # MuJoCo would reset the state and carry on
    run.measured_pose()
    with pytest.raises(qpguide.SimulationError, match=r"non-finite.*\[MuJoCo: Nan, Inf"):
        run.advance(0, np.zeros(3))
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT in the user's directory


def test_user_models_whose_contact_forces_cannot_be_read_are_refused(tmp_path: Path) -> None:
    """The plant reads normal, tangent, tangent: elliptic cones with condim >= 3 only.

    A pyramidal user model once gave a summed normal force of 21.8 N for m g = 78.5 N.
    """
    xml = build_model(volksbot()).xml
    pyramidal = user_robot(tmp_path, xml.replace('cone="elliptic"', 'cone="pyramidal"'),
                           "pyramidal.xml")
    with pytest.raises(ModelError, match=r"volksbot\.toml: field 'contact\.mjcf'.*pyramidal\.xml"
                       r" uses pyramidal friction cones.*<option cone=\"elliptic\"/>"):
        build_model(pyramidal)
    rollers = 'conaffinity="1" condim="3"'
    assert rollers in xml
    frictionless = user_robot(tmp_path, xml.replace(rollers, 'conaffinity="1" condim="1"'),
                              "condim1.xml")
    with pytest.raises(ModelError, match=r"field 'contact\.mjcf'.*condim1\.xml.*condim 1.*"
                       r"condim=\"3\""):
        make_plant("mujoco", frictionless)


def test_contacts_outside_the_solver_carry_no_force(tmp_path: Path) -> None:
    """Contacts within a roller's margin but beyond its gap have efc_address -1."""
    xml = build_model(volksbot()).xml.replace(
        'conaffinity="1" condim="3"', 'conaffinity="1" margin="0.01" gap="0.01" condim="3"')
    robot = user_robot(tmp_path, xml)
    mm = build_model(robot)
    d = mujoco.MjData(mm.model)
    d.qpos[:] = mm.settled
    mujoco.mj_forward(mm.model, d)
    assert np.any(d.contact.efc_address[:d.ncon] < 0) and np.any(d.contact.efc_address >= 0)
    res = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0, 0.5,
                   plant="mujoco", lowlevel="computed_torque")
    assert res.signals["traction_ratio"].max() <= 1.0 + 1e-6  # read f[-1]: 1.53
    weight = robot.require_dynamics().mass * GRAVITY
    assert res.signals["normal_force"][-10:].sum(axis=1).mean() == pytest.approx(weight, rel=0.05)


def test_a_new_robot_never_gets_the_model_of_a_dead_one(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """The model cache is keyed on id(robot), and a dead robot's id is soon reused.

    Seen with robots replaced in a loop (12 and 24 rollers in turn, gc.collect() between);
    here every robot gets the same id, which is what reuse amounts to.
    """
    import qpguide.sim.plants.mujoco_model as mujoco_model

    monkeypatch.setattr(mujoco_model, "id", lambda obj: 1, raising=False)
    base = volksbot()
    for n in (12, 24, 12):
        robot = dataclasses.replace(base, contact=ContactParams(rollers=(n,)))
        assert [g.count for g in build_model(robot).rollers] == [n, n, n]
        del robot
        gc.collect()


def vertical_speed(run: Any) -> float:
    """Vertical speed of the whole robot's centre of mass in a MuJoCo run [m/s]."""
    mujoco.mj_forward(run.m, run.d)  # derived quantities only; the next step recomputes them
    mujoco.mj_subtreeVel(run.m, run.d)
    return float(run.d.subtree_linvel[run.mm.chassis_body][2])


def test_contact_impulses_sum_every_physics_step() -> None:
    """With physics steps shorter than the low-level period, every step's forces count.

    The summed normal impulse over a guidance step is the change of the robot's vertical
    momentum plus the weight's impulse (the floor's normal is vertical). Sampling one
    physics step per low-level period missed this by 6 % at 2 steps and 16 % at 4.
    """
    for timestep in (0.0005, 0.00025):
        robot = with_contact("volksbot", timestep=timestep)
        mass = robot.require_dynamics().mass
        dt = 0.01
        run = make_plant("mujoco", robot, lowlevel="computed_torque").start((0, 0, 0), dt, 30)
        assert run.substeps == round(1e-3 / timestep)
        command = robot.J @ np.array([0.45, 0.0, 0.0])  # gross slip: chattering contacts
        for k in range(30):
            v0 = vertical_speed(run)
            run.measured_pose()
            run.advance(k, command)
            impulse = float(run.normal[k].sum()) * dt
            expected = mass * (vertical_speed(run) - v0) + mass * GRAVITY * dt
            assert impulse == pytest.approx(expected, rel=1e-3)


def test_a_lifted_wheel_is_judged_by_its_mean_normal_force() -> None:
    """No load means a mean normal force at most _NO_LOAD [N], whatever mu and the count."""
    run = make_plant("mujoco", volksbot()).start((0.0, 0.0, 0.0), 0.01, 1)
    steps = 10
    # Wheel 0: 0.5 nN on average (lifted); wheel 1: 10 nN at mu = 0.05 (in contact).
    # Per wheel: normal impulse, mu times it, tangential impulse vector (x, y, z).
    acc = work_views(run._work, 3)[8]
    acc[:] = [[5e-10 * steps, 0.6 * 5e-10 * steps, 1e-10, 0.0, 0.0],
              [1e-8 * steps, 0.05 * 1e-8 * steps, 1e-10, 0.0, 0.0],
              [10.0 * steps, 0.6 * 10.0 * steps, 1.0, 0.0, 0.0]]
    out = np.zeros(6 * 3 + 5)
    step_record(run._work, run.d.qvel, run.d.qpos, run.fq, run.mm.free_dof, steps, out)
    ratio, normal = out[9:12], out[12:15]
    np.testing.assert_allclose(normal, [5e-10, 1e-8, 10.0])
    assert not acc.any()  # the sums start again
    assert math.isinf(ratio[0])
    assert ratio[1] == pytest.approx(1e-10 / (0.05 * 1e-8 * steps))
    assert ratio[2] == pytest.approx(1.0 / (6.0 * steps))


def test_an_unstable_model_at_rest_writes_no_mujoco_log(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    xml = build_model(volksbot()).xml
    assert 'gravity="0 0 -9.81"' in xml
    robot = user_robot(tmp_path, xml.replace('gravity="0 0 -9.81"', 'gravity="0 0 -1e12"'))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    with pytest.raises(ModelError, match="unstable at rest") as error:
        build_model(robot)
    assert list(cwd.iterdir()) == []  # no MUJOCO_LOG.TXT in the user's directory
    assert mujoco.get_mju_user_warning() is None  # the handler is MuJoCo's own again
    assert str(error.value).startswith(f"{tmp_path / 'volksbot.toml'}: ")
    assert "[MuJoCo: Nan, Inf or huge value in QACC" in str(error.value)


def reference_run(robot: qpguide.Robot, lowlevel: str, commands: Any, dt: float
                  ) -> dict[str, Any]:
    """The MuJoCo plant's run written out in Python, another formulation than the plant's.

    Per low-level period the plant's low-level loop (its plain-Python call) on the
    wheel speeds; per physics step the quasi-static motor of the dynamic plant
    (:func:`~qpguide.robot.motor.quasi_static_current`, :func:`~qpguide.robot.motor.wheel_torque`,
    numpy) as ``qfrc_applied``, ``mj_step`` of the bindings, and the wheels' contact forces
    from ``mj_contactForce`` on ``data.contact`` (not the plant's contact sensors).
    """
    from qpguide.robot.motor import quasi_static_current, wheel_torque
    from qpguide.sim.plants.mujoco_model import quat_yaw

    plant = make_plant("mujoco", robot, lowlevel=lowlevel)
    run: Any = plant.start(PAPER_POSE0, dt, 1)  # its initial state, model and loop
    m, d, mm, ll = run.m, run.d, run.mm, run.ll
    motor = run.rigid.params.motor
    assert run.motor.quasi_static
    ll.reset()
    dofs = mm.wheel_dofs
    steps = run.ticks * run.substeps
    qd = d.qvel[dofs].copy()
    out: dict[str, list[Any]] = {"pose": [], "qdot": [], "voltage": [], "torque": [],
                                 "normal": [], "ratio": []}
    force = np.zeros(6)
    for cmd in commands:
        acc_n, acc_l, acc_t = np.zeros(3), np.zeros(3), np.zeros((3, 3))
        for _ in range(run.ticks):
            volt = np.array(ll.voltage(list(cmd), [0.0] * 3, qd.tolist()))
            for _ in range(run.substeps):
                tau = wheel_torque(quasi_static_current(volt, d.qvel[dofs], motor), motor)
                d.qfrc_applied[dofs] = tau
                mujoco.mj_step(m, d)
                for i in range(d.ncon):
                    g0, g1 = d.contact.geom[i]
                    h = mm.geom_wheel[g0] if mm.geom_wheel[g0] >= 0 else mm.geom_wheel[g1]
                    if h < 0:
                        continue
                    mujoco.mj_contactForce(m, d, i, force)
                    frame = d.contact.frame[i].reshape(3, 3)
                    acc_n[h] += force[0]
                    acc_l[h] += d.contact.friction[i][0] * force[0]
                    acc_t[h] += force[1] * frame[1] + force[2] * frame[2]
            qd = d.qvel[dofs].copy()
        q = d.qpos[mm.free_qpos:mm.free_qpos + 7]
        out["pose"].append([q[0], q[1], quat_yaw(q[3:])])
        out["qdot"].append(qd)
        out["voltage"].append(volt)
        out["torque"].append(tau)
        out["normal"].append(acc_n / steps)
        out["ratio"].append(np.linalg.norm(acc_t, axis=1) / acc_l)
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("lowlevel", ["pid", "computed_torque"])
def test_the_compiled_loop_runs_what_a_python_reference_run_does(lowlevel: str) -> None:
    """The plant's compiled loop (laws, motors, mj_step, contact sensors) against
    :func:`reference_run` on the same commands: the same trajectory, to rounding."""
    robot = volksbot()
    dt, K = 0.01, 40
    res = simulate(robot, make_controller("sigma", robot, priority="position"),
                   paper_reference(), PAPER_POSE0, K * dt, dt, plant="mujoco", lowlevel=lowlevel)
    ref = reference_run(robot, lowlevel, res.qdot_cmd, dt)
    pose = res.pose[1:].copy()
    pose[:, 2] = np.angle(np.exp(1j * pose[:, 2]))  # the reference's heading is wrapped
    np.testing.assert_allclose(pose, ref["pose"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.qdot, ref["qdot"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.signals["voltage"], ref["voltage"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.signals["torque"], ref["torque"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.signals["normal_force"], ref["normal"], rtol=1e-9)
    np.testing.assert_allclose(res.signals["traction_ratio"], ref["ratio"], rtol=1e-9)
    assert res.signals["torque"].std() > 0.1 and res.signals["traction_ratio"].max() > 0.5


def test_the_stepped_motor_solves_the_motor_equation() -> None:
    """drive_torque of the inductive motor against RK4 on current_derivative (the dynamic
    plant's equation): the current after the step and the mean current over it."""
    from qpguide.robot.motor import MotorDrive, current_derivative, limit_current

    motor = youbot().require_dynamics().motor
    h = 1e-3
    drive = MotorDrive(motor, False, h)
    assert not drive.quasi_static
    n = motor.resistance.size
    rng = np.random.default_rng(3)
    for _ in range(20):
        u = rng.uniform(-0.5, 0.5, n) * motor.supply_voltage
        qdot = rng.uniform(-5.0, 5.0, n)
        i0 = rng.uniform(-0.3, 0.3, n) * motor.current_limit
        drive.current = i0.tolist()
        tau = np.array(drive.torque(u.tolist(), qdot.tolist()))
        # RK4 on (i, charge), di/dt from the motor equation, dq/dt = i: the mean current
        # over the step is q(h) / h.
        def f(x: Any, u: Any = u, qdot: Any = qdot) -> Any:
            return np.concatenate([current_derivative(x[:n], u, qdot, motor), x[:n]])

        x, sub = np.concatenate([i0, np.zeros(n)]), 200
        hs = h / sub
        for _ in range(sub):
            k1 = f(x)
            k2 = f(x + 0.5 * hs * k1)
            k3 = f(x + 0.5 * hs * k2)
            k4 = f(x + hs * k3)
            x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        i, total = x[:n], x[n:] / h
        np.testing.assert_allclose(drive.current, limit_current(i, motor), rtol=1e-9)
        np.testing.assert_allclose(tau, motor.torque_gain * limit_current(total, motor),
                                   rtol=1e-6)


def test_a_wheel_that_meets_the_floor_with_two_frictions_is_refused(tmp_path: Path) -> None:
    """The traction ratio needs one mu per wheel (the contact sensors report no geoms)."""
    xml = build_model(volksbot()).xml
    roller = 'contype="0" conaffinity="1" condim="3" friction="0.6 0 0"'
    assert roller in xml
    mixed = user_robot(tmp_path, xml.replace(
        roller, 'contype="0" conaffinity="1" condim="3" friction="0.2 0 0" priority="1"', 1))
    with pytest.raises(ModelError, match=r"volksbot\.toml: field 'contact\.mjcf': wheel 0's "
                       r"geoms meet the floor .*\[0\.2, 0\.6\].*one friction"):
        build_model(mixed)


def test_a_low_level_loop_of_another_class_runs_from_python_with_the_same_result() -> None:
    """A subclass of PIDServo (which might have a law of its own) is called from Python
    every period; not overriding anything, it runs the compiled PID's trajectory exactly."""
    from qpguide.lowlevel import PIDServo

    class MyServo(PIDServo):
        calls = 0

        def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                    qdot: list[float]) -> list[float]:
            MyServo.calls += 1
            return super().voltage(qdot_ref, qddot_ref, qdot)

    robot = volksbot()
    law = make_controller("sigma", robot, priority="position")
    compiled = simulate(robot, law, paper_reference(), PAPER_POSE0, 0.3, plant="mujoco",
                        lowlevel="pid", feedback="odometry")
    plant = make_plant("mujoco", robot, lowlevel="pid")
    model = plant.motor_model(1e-3)
    mine = MyServo(model, 1e-3)
    assert mine.gains == plant.lowlevel_loop(model, 1e-3).gains
    python = simulate(robot, law, paper_reference(), PAPER_POSE0, 0.3, plant="mujoco",
                      lowlevel=mine, feedback="odometry")
    assert MyServo.calls == 300
    for name in ("pose", "qdot", "qdot_cmd", "twist"):
        np.testing.assert_array_equal(getattr(python, name), getattr(compiled, name))
    for name in ("voltage", "torque", "traction_ratio", "normal_force", "pose_measured"):
        np.testing.assert_array_equal(python.signals[name], compiled.signals[name])


def test_a_user_model_with_sensors_of_its_own_runs_as_the_generated_one(tmp_path: Path) -> None:
    """The plant's contact sensors come after the model's own (found by name)."""
    xml = build_model(volksbot()).xml
    assert xml.rstrip().endswith("</mujoco>")
    own = xml.rstrip().removesuffix("</mujoco>") + (
        '<sensor><jointpos joint="wheel0"/><touch site="nowhere"/></sensor></mujoco>')
    own = own.replace('<freejoint name="chassis" />',
                      '<freejoint name="chassis" /><site name="nowhere" size="0.01" />')
    robot = user_robot(tmp_path, own)
    assert build_model(robot).model.nsensor == 2 + 3
    res = simulate(robot, make_controller("sigma", robot), paper_reference(), PAPER_POSE0, 0.3,
                   plant="mujoco")
    gen = simulate(volksbot(), make_controller("sigma", volksbot()), paper_reference(),
                   PAPER_POSE0, 0.3, plant="mujoco")
    np.testing.assert_array_equal(res.pose, gen.pose)
    np.testing.assert_array_equal(res.signals["traction_ratio"], gen.signals["traction_ratio"])
