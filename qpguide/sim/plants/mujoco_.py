"""The contact-physics plant on MuJoCo: passive rollers, friction, wheels that slip.

The robot of :mod:`.mujoco_model` (generated from the model file, or a user's
MJCF) runs behind the same DC motors and low-level loops as the dynamic plant
(:mod:`.motor_driven`): every low-level period the loop maps the wheel-speed
reference and the measured wheel speeds (the hinges' velocities: encoders) to
voltages; the motors (:class:`~qpguide.robot.motor.MotorDrive`) turn them into
axle torques at every physics step; MuJoCo advances the chassis, the wheels
and every roller against the floor. Computed torque keeps the project's
rigid-body, no-slip model (:mod:`qpguide.robot.dynamics`) as its internal
model, so here it meets a plant it does not know exactly. The PID gains are
designed on the same rigid-body model.

Result (``t_{k+1}`` values, like the dynamic plant): ``pose``, body ``twist``
(the yaw-frame velocity of ``c`` and the vertical angular velocity) and the
wheel speeds ``qdot``. ``signals`` per guidance step: ``voltage`` [V],
``current`` [A], ``torque`` [N m]; ``slip`` [m/s], the residual of the rolling
constraint ``rho_h cos gamma_h ((J xi)_h - qdot_h)`` of each wheel (its slip
speed along the driven direction; zero without slip); ``traction_ratio``, each
wheel's tangential contact impulse over the step against ``mu`` times its
normal impulse (1 at gross slip, ``inf`` for a wheel without contact over the
whole step); ``normal_force`` [N], its mean over the step; ``height`` [m] and
``tilt`` [rad] of the chassis; ``pose_measured`` (what the guidance saw).
``meta`` adds the peaks.

Impulses over a step rather than forces of a physics step: MuJoCo's convex
contact model (which drops strict complementarity, so that slip can only
start with some motion along the normal) makes a sliding roller chatter on
the floor; under gross slip its normal force alternates between zero and a
multiple of its load from one millisecond to the next, while its impulse over
a guidance step stays the load and obeys Coulomb's law
(``tests/test_mujoco.py`` measures both).

A MuJoCo warning (an unstable or non-finite state, which MuJoCo answers by
resetting the simulation) stops the run with a
:class:`~qpguide.errors.SimulationError`, never a silent wrong number.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError, SimulationError, SizeLimitError
from qpguide.lowlevel import LowLevelController
from qpguide.robot.contact import friction_coefficient
from qpguide.robot.dynamics import DynamicModel
from qpguide.robot.model import Robot
from qpguide.robot.motor import MotorDrive
from qpguide.sim.plants.base import PlantRun
from qpguide.sim.plants.motor_driven import (
    LoopTiming,
    MotorDrivenPlant,
    MotorDrivenRun,
    check_voltage,
)
from qpguide.sim.plants.mujoco_model import (
    MujocoModel,
    build_model,
    mujoco_warnings,
    quat_mul,
    quat_yaw,
    yaw_quat,
)
from qpguide.tasks import wrap_angle

__all__ = ["MujocoPlant", "SLIPPING_RATIO", "MAX_PHYSICS_STEPS"]

MAX_PHYSICS_STEPS = 20_000
"""Most MuJoCo steps per guidance step (low-level ticks x physics steps per tick).

A MuJoCo step of the generated robot costs tens of microseconds, so this is
about a second of computing per guidance step; more is a ``[contact]
timestep`` far below the guidance period (:class:`~qpguide.errors.SizeLimitError`)."""

Array = NDArray[np.float64]

SLIPPING_RATIO = 1.0 - 1e-3
"""The MuJoCo plant's slip rule: a wheel counts as slipping (``traction_exceeded``)
where its traction ratio is at least this. Contact physics caps the ratio at 1
(Coulomb's law), and a sliding contact sits at 1 to within the solver's
tolerance, so the test allows 0.1 % below it."""

_NO_LOAD = 1e-9
"""A wheel whose normal force is at or below this [N] has lost contact."""


class _MujocoRun(MotorDrivenRun):
    def __init__(self, plant: MujocoPlant, pose0: tuple[float, float, float], dt: float,
                 n_steps: int, timing: LoopTiming, model: DynamicModel,
                 ll: LowLevelController, mm: MujocoModel, substeps: int) -> None:
        import mujoco

        super().__init__(plant, pose0, dt, n_steps, timing, ll)
        N = self.N
        self.mj = mujoco
        self.mm = mm
        self.m = mm.model
        self.d = mujoco.MjData(self.m)
        self.substeps = substeps
        self.rigid = model
        self.motor = MotorDrive(model.params.motor, model.quasi_static, float(self.m.opt.timestep))
        d = self.d
        d.qpos[:] = mm.settled
        fq = mm.free_qpos
        d.qpos[fq] = pose0[0]
        d.qpos[fq + 1] = pose0[1]
        d.qpos[fq + 3:fq + 7] = quat_mul(yaw_quat(pose0[2]), mm.settled[fq + 3:fq + 7])
        with mujoco_warnings():
            mujoco.mj_forward(self.m, d)
        self.dofs = mm.wheel_dofs.tolist()
        self._dof_index = mm.wheel_dofs
        self.qadr = mm.wheel_qpos.tolist()
        self.fq, self.fd = fq, mm.free_dof
        self.J = plant.robot.J
        self.rc = np.array([w.radius * math.cos(w.gamma) for w in plant.robot.wheels])
        K = n_steps
        self.normal = np.empty((K, N))
        self.slip = np.empty((K, N))
        self.height = np.empty(K)
        self.tilt = np.empty(K)
        self.qd = [float(d.qvel[j]) for j in self.dofs]
        self.angles = [float(d.qpos[j]) for j in self.qadr]
        self.yaw = quat_yaw(d.qpos[fq + 3:fq + 7])
        self.phi = float(pose0[2])
        W = mujoco.mjtWarning
        self._bad = [W.mjWARN_BADQACC, W.mjWARN_BADQPOS, W.mjWARN_BADQVEL, W.mjWARN_BADCTRL]
        self._geom_wheel = mm.geom_wheel.tolist()
        self._acc_n = [0.0] * N
        self._acc_l = [0.0] * N
        self._acc_t = [[0.0, 0.0, 0.0] for _ in range(N)]
        self.motor.reset()

    # ---------------------------------------------------------------- contacts
    def _accumulate_contacts(self) -> None:
        """Add this physics step's contact forces of each wheel to the step's impulse sums.

        The floor contacts of a wheel's rollers: normal force, ``mu`` times it,
        and the tangential force vector in the world frame (plain floats: a
        handful of contacts, where numpy's call overhead would dominate). A
        contact's forces are read as normal, tangent, tangent (elliptic cones,
        ``condim >= 3``, which :func:`.build_model` ensures); a contact outside
        the solver (``efc_address < 0``, e.g. within a geom's margin but not
        its gap) carries no force.
        """
        d = self.d
        n = d.ncon
        if n == 0:
            return
        con = d.contact
        geom = con.geom.tolist()
        adr = con.efc_address.tolist()
        frame = con.frame.tolist()
        friction = con.friction.tolist()
        f = d.efc_force
        gw = self._geom_wheel
        acc_n, acc_l, acc_t = self._acc_n, self._acc_l, self._acc_t
        for i in range(n):
            g0, g1 = geom[i]
            h = gw[g0] if gw[g0] >= 0 else gw[g1]
            if h < 0:
                continue
            a = adr[i]
            if a < 0:
                continue
            fn, f1, f2 = float(f[a]), float(f[a + 1]), float(f[a + 2])
            fm = frame[i]
            acc_n[h] += fn
            acc_l[h] += friction[i][0] * fn
            t = acc_t[h]
            t[0] += f1 * fm[3] + f2 * fm[6]
            t[1] += f1 * fm[4] + f2 * fm[7]
            t[2] += f1 * fm[5] + f2 * fm[8]

    def _step_contacts(self, steps: int) -> tuple[Array, Array]:
        """Mean normal force [N] and traction ratio of each wheel over the step; then zero.

        ``steps``: the physics steps the sums ran over. The ratio is the step's
        tangential impulse over ``mu`` times its normal impulse: MuJoCo's
        convex contact model makes a sliding contact chatter in the normal
        direction (slip can only start with some normal motion), so
        single-step forces of a slipping wheel are impulsive; their sums over
        a guidance step obey Coulomb's law. ``inf`` for a wheel whose mean
        normal force over the step is at most :data:`_NO_LOAD` (lifted).
        """
        N = self.N
        normal = np.array(self._acc_n) / steps
        ratio = np.empty(N)
        for h in range(N):
            t = self._acc_t[h]
            lim = self._acc_l[h]
            tang = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
            ratio[h] = tang / lim if normal[h] > _NO_LOAD else math.inf
        self._acc_n = [0.0] * N
        self._acc_l = [0.0] * N
        self._acc_t = [[0.0, 0.0, 0.0] for _ in range(N)]
        return normal, ratio

    # ------------------------------------------------------------------- run
    def advance(self, k: int, qdot_cmd: Array) -> None:
        self.measured[k] = self._k_measured
        d = self.d
        sensor, motor = self.sensor, self.motor
        qvel, qpos = d.qvel, d.qpos
        fq = self.fq
        t = k * self.dt
        # MuJoCo's warnings become this run's error (not MUJOCO_LOG.TXT in the cwd).
        with mujoco_warnings() as heard:
            try:
                qd, volt, tau, angles, pose = self._physics_ticks(k, t, qdot_cmd.tolist())
            except SimulationError as error:
                if heard:
                    raise SimulationError(f"{error} [MuJoCo: {heard[0].strip()}]") from None
                raise
        if not math.isfinite(float(np.sum(qpos))) or not math.isfinite(float(np.sum(qvel))):
            raise SimulationError(f"mujoco plant: the state became non-finite at t = "
                                  f"{t + self.dt:.4g} s; lower [contact] timestep")
        sensor.end_step(pose)
        self.pose = pose
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        v = qvel[self.fd:self.fd + 3]
        quat = qpos[fq + 3:fq + 7]
        w_, x_, y_, z_ = (float(a) for a in quat)
        wz_row = (2.0 * (x_ * z_ - w_ * y_), 2.0 * (y_ * z_ + w_ * x_),
                  1.0 - 2.0 * (x_ * x_ + y_ * y_))
        om = qvel[self.fd + 3:self.fd + 6]
        w = float(wz_row[0] * om[0] + wz_row[1] * om[1] + wz_row[2] * om[2])
        vx, vy = float(c * v[0] + s * v[1]), float(-s * v[0] + c * v[1])
        self.twist = (vx, vy, w)
        qdot = np.array(qd)
        self.qdot = qdot
        self.slip[k] = self.rc * (self.J @ np.array(self.twist) - qdot)
        self.voltage[k] = volt
        self.current[k] = motor.current
        self.torque[k] = tau
        normal, ratio = self._step_contacts(self.ticks * self.substeps)
        self.ratio[k] = ratio
        self.normal[k] = normal
        self.height[k] = float(qpos[fq + 2])
        self.tilt[k] = math.acos(max(-1.0, min(1.0, wz_row[2])))
        self.qd, self.volt, self.angles = qd, volt, angles

    def _physics_ticks(self, k: int, t: float, qref: list[float]
                       ) -> tuple[list[float], list[float], list[float], list[float],
                                  tuple[float, float, float]]:
        """Guidance step ``k`` of low-level periods, motor updates and physics steps.

        Returns the wheel speeds, voltages, torques, wheel angles and the planar
        pose at its end.
        """
        mj, m, d = self.mj, self.m, self.d
        motor, sensor = self.motor, self.sensor
        qadr = self.qadr
        Ts, sub = self.Ts, self.substeps
        per_tick, odometry = sensor.per_tick, sensor.odometry
        zeros = self.zeros
        ll = self.ll
        qd, volt = self.qd, self.volt
        tau: list[float] = zeros
        angles = self.angles
        pose = self.pose
        late = None if self.setpoints is None else self.setpoints.step(k, qref)
        between = self.between[k]
        qfrc, qvel, qpos = d.qfrc_applied, d.qvel, d.qpos
        step = mj.mj_step
        accumulate = self._accumulate_contacts
        index = self._dof_index
        warnings = [d.warning[w] for w in self._bad]
        for j in range(self.ticks):
            if late is not None:
                qref = late[j]
            volt = ll.voltage(qref, zeros, qd)
            if not math.isfinite(sum(volt)):  # one float test per tick; sums may overflow
                check_voltage(volt, ll, t + j * Ts)
            u = motor.applied(volt)
            for s_ in range(sub):
                if s_:
                    qd = qvel[index].tolist()
                tau = motor.torque(u, qd)
                qfrc[index] = tau
                step(m, d)
                accumulate()
            if warnings[0].number or warnings[1].number or warnings[2].number or warnings[3].number:
                raise SimulationError(
                    f"mujoco plant: MuJoCo found the state or the accelerations non-finite at "
                    f"t = {t + (j + 1) * Ts:.4g} s (an unstable simulation, which MuJoCo answers "
                    "by resetting its state): lower [contact] timestep or soften the contact "
                    "(time_constant)")
            qd = qvel[index].tolist()
            if per_tick:
                pose = self._planar_pose()
                inc = zeros
                if odometry:
                    new = [float(qpos[i]) for i in qadr]
                    inc = [a - b for a, b in zip(new, angles, strict=True)]
                    angles = new
                sensor.tick(pose, inc)
                between[j] = pose
            else:
                between[j] = self._planar_pose(keep=False)
        if not per_tick:
            # The heading is unwrapped once per guidance step, as the guidance reads it: an
            # unwrap per tick would sum other increments and move its last bits.
            pose = self._planar_pose()
        return qd, volt, tau, angles, pose

    def _planar_pose(self, keep: bool = True) -> tuple[float, float, float]:
        """``(x, y, phi)`` of the chassis now, ``phi`` unwrapped from the last kept pose;
        ``keep=False`` leaves the unwrapping where it was."""
        q = self.d.qpos
        fq = self.fq
        yaw = quat_yaw(q[fq + 3:fq + 7])
        phi = self.phi + wrap_angle(yaw - self.yaw)
        if keep:
            self.phi, self.yaw = phi, yaw
        return (float(q[fq]), float(q[fq + 1]), phi)

    def finish(self) -> tuple[dict[str, Any], dict[str, Array]]:
        meta, signals = self.record("mujoco", self.rigid.motor_model, SLIPPING_RATIO,
                                    inclusive=True)
        slip = np.abs(self.slip)
        K = slip.shape[0]
        meta.update({
            "physics_step": float(self.m.opt.timestep),
            "mujoco_model": self.mm.source,
            "mu": self.mm.mu,
            "slip_peak": float(slip.max()) if K else 0.0,
            "slip_rms": float(np.sqrt(np.mean(slip * slip))) if K else 0.0,
        })
        if self.sensor.camera:
            meta["camera_fixes"] = self.sensor.fixes
        signals.update(slip=self.slip, normal_force=self.normal, height=self.height,
                       tilt=self.tilt)
        return meta, signals


class MujocoPlant(MotorDrivenPlant):
    """Contact physics on MuJoCo behind DC motors and a low-level loop (module docstring).

    Parameters
    ----------
    robot, lowlevel, lowlevel_options, lowlevel_rate, motor, pose_noise, delay, seed, params
        As for :class:`~qpguide.sim.plants.motor_driven.MotorDrivenPlant`.
    actuation_delay, start_delay
        As for :class:`~qpguide.sim.plants.motor_driven.MotorDrivenPlant`.
    floor_friction : float, optional
        The floor's friction coefficient [-], replacing the model file's
        (``[contact] floor_friction``, else ``dynamics.mu``). MuJoCo takes the
        larger of it and the rollers' friction, so a value below the rollers'
        changes nothing (:mod:`qpguide.robot.contact`); a user's MJCF keeps
        its own.
    **sensing
        ``feedback`` and the camera options (:mod:`qpguide.sim.sensing`).

    Raises
    ------
    ModelError
        No ``[dynamics]`` section, or a user MJCF file that does not match.
    """

    name = "mujoco"

    def __init__(self, robot: Robot, lowlevel: str | LowLevelController | None = None, *,
                 floor_friction: float | None = None, **options: Any) -> None:
        super().__init__(robot, lowlevel, **options)
        self.floor_friction = (None if floor_friction is None else friction_coefficient(
            "floor_friction", floor_friction, error=OptionError))
        self.model = build_model(robot, self.floor_friction)

    def substeps(self, Ts: float) -> int:
        """Physics steps per low-level period.

        Raises
        ------
        OptionError
            The physics step does not divide the low-level period.
        """
        h = float(self.model.model.opt.timestep)
        if not Ts / h <= MAX_PHYSICS_STEPS + 0.5:
            raise SizeLimitError(f"{self.robot.source}: field 'contact.timestep': {h} s is "
                                 f"{Ts / h:.3g} physics steps per low-level period {Ts} s, more "
                                 f"than MAX_PHYSICS_STEPS = {MAX_PHYSICS_STEPS}; raise it")
        n = validate.whole_multiple(Ts, h, tol=1e-9 * Ts, minimum=1)
        if n is None:
            raise OptionError(f"{self.robot.source}: field 'contact.timestep': {h} s does not "
                              f"divide the low-level period {Ts} s; choose a timestep that does")
        return n

    def start(self, pose0: tuple[float, float, float], dt: float, n_steps: int) -> PlantRun:
        timing = self.timing(dt)
        substeps = self.substeps(timing.period)
        if timing.ticks * substeps > MAX_PHYSICS_STEPS:
            raise SizeLimitError(
                f"{self.robot.source}: field 'contact.timestep': "
                f"{float(self.model.model.opt.timestep)} s makes {timing.ticks} x {substeps} = "
                f"{timing.ticks * substeps} physics steps per guidance step dt = {dt} s, more "
                f"than MAX_PHYSICS_STEPS = {MAX_PHYSICS_STEPS}; raise the timestep or lower dt")
        model = self.motor_model(timing.period)
        ll = self.lowlevel_loop(model, timing.period)
        return _MujocoRun(self, pose0, dt, n_steps, timing, model, ll, self.model, substeps)

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "floor_friction": self.floor_friction}
