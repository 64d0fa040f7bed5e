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
from qpguide.lowlevel import ComputedTorque, LowLevelController, PIDServo
from qpguide.lowlevel.computed_torque import computed_torque_voltage
from qpguide.lowlevel.pid import pid_voltage
from qpguide.robot.contact import friction_coefficient
from qpguide.robot.dynamics import DynamicModel
from qpguide.robot.model import Robot
from qpguide.robot.motor import MotorDrive, drive_applied, drive_torque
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
    physics_step_function,
    quat_mul,
    quat_yaw,
    yaw_quat,
)
from qpguide.tasks import wrap_angle
from qpguide.util.jit import compiled, kernel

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


LAW_GIVEN, LAW_PID, LAW_COMPUTED_TORQUE = 0, 1, 2
"""Who makes the voltages in :func:`physics_ticks`: the caller (any low-level loop, one
period per call), the PID law or the computed-torque law (compiled)."""


@kernel
def accumulate_contacts(sensordata: Array, sensors: Any, wheel_mu: Array, acc: Array) -> bool:
    """Add this physics step's contact forces of each wheel to the step's impulse sums.

    Per wheel, its contact sensor's contacts (:data:`.mujoco_model.CONTACT_SLOT`
    values each, a zero normal past the last): into ``acc[h]`` the normal
    force, ``mu`` times it and the tangential force vector in the world frame
    ``f1 t1 + f2 t2``, ``t2 = n x t1`` (MuJoCo's frame: elliptic cones,
    ``condim >= 3``, which :func:`.build_model` ensures). A contact outside the
    solver (``efc_address < 0``) reports no force. Returns ``False`` when a
    sensor reported as many contacts as it has room for (it may have dropped
    some).
    """
    for h in range(sensors.shape[0]):
        adr = sensors[h, 0]
        count = sensors[h, 1]
        mu = wheel_mu[h]
        for c in range(count):
            b = adr + c * 9
            nx, ny, nz = sensordata[b + 3], sensordata[b + 4], sensordata[b + 5]
            if nx == 0.0 and ny == 0.0 and nz == 0.0:
                break
            if c == count - 1:
                return False
            fn, f1, f2 = sensordata[b], sensordata[b + 1], sensordata[b + 2]
            ax, ay, az = sensordata[b + 6], sensordata[b + 7], sensordata[b + 8]
            acc[h, 0] += fn
            acc[h, 1] += mu * fn
            acc[h, 2] += f1 * ax + f2 * (ny * az - nz * ay)
            acc[h, 3] += f1 * ay + f2 * (nz * ax - nx * az)
            acc[h, 4] += f1 * az + f2 * (nx * ay - ny * ax)
    return True


@kernel
def physics_ticks(step: Any, m: int, d: int, law: int, qrefs: Array, qvel: Array, qpos: Array,
                  qfrc: Array, sensordata: Array, dofs: Any, qadr: Any, fq: int, sub: int,
                  P: Array, pid_state: Array, has_d: bool, I: Array, C1: Array,
                  ct_rows: Array, M: Array, wc: float, kd: float, scratch: Array,
                  C: Array, quasi_static: bool, current: Array, sensors: Any,
                  wheel_mu: Array, acc: Array, qd: Array, volt: Array, u: Array,
                  tau: Array, between: Array, angles: Array, heading: Array,
                  per_tick: bool, keep: bool) -> int:
    """Low-level periods of a guidance step: law, motors and MuJoCo steps, compiled.

    Per period ``j`` (a row of ``qrefs``, the wheel-speed set-points): the
    voltages ``volt`` from the law (``law``: :data:`LAW_PID`,
    :data:`LAW_COMPUTED_TORQUE`, or :data:`LAW_GIVEN`: ``volt`` as given, one
    period); then ``sub`` physics steps, each with the motor torques
    (:func:`~qpguide.robot.motor.drive_torque` on the wheel speeds at its
    start) as ``qfrc_applied`` on the wheel hinges, MuJoCo's ``mj_step``
    (``step``, called on the model and data addresses ``m`` and ``d``) and
    :func:`accumulate_contacts`. After the period: the wheel speeds ``qd``, the
    wheel angles ``angles[j]`` and the planar pose ``between[j]``, its
    heading unwrapped from ``heading = (yaw, phi)`` of the last kept pose:
    kept every period with ``per_tick``, else only after the last row with
    ``keep`` (the guidance step's end, where the guidance reads it; an unwrap
    per period would sum other increments and move its last bits).
    ``pid_state`` rows: the integrators, the filtered derivatives and the
    last measurements.

    Returns 0, ``1 + j`` when the voltages of period ``j`` are not finite
    (``volt`` holds them), or ``-(1 + j)`` when a contact sensor was full in
    period ``j``.
    """
    n = qd.shape[0]
    zeros = scratch[n:]
    yaw0, phi0 = heading[0], heading[1]
    for j in range(qrefs.shape[0]):
        qref = qrefs[j]
        if law == 1:
            pid_voltage(qref, qd, pid_state[2], pid_state[0], pid_state[1], P, has_d, volt)
        elif law == 2:
            computed_torque_voltage(qref, zeros, qd, I, C1, ct_rows, M, wc, kd,
                                    scratch[:n], volt)
        total = 0.0
        for h in range(n):
            total += volt[h]
        if not math.isfinite(total):  # one float test per period; sums may overflow
            return 1 + j
        drive_applied(volt, C, u)
        for s_ in range(sub):
            if s_:
                for h in range(n):
                    qd[h] = qvel[dofs[h]]
            drive_torque(u, qd, current, C, quasi_static, tau)
            for h in range(n):
                qfrc[dofs[h]] = tau[h]
            step(m, d)
            if not accumulate_contacts(sensordata, sensors, wheel_mu, acc):
                return -(1 + j)
        for h in range(n):
            qd[h] = qvel[dofs[h]]
            angles[j, h] = qpos[qadr[h]]
        yaw = quat_yaw(qpos[fq + 3:fq + 7])
        phi = phi0 + wrap_angle(yaw - yaw0)
        between[j, 0] = qpos[fq]
        between[j, 1] = qpos[fq + 1]
        between[j, 2] = phi
        if per_tick or (keep and j == qrefs.shape[0] - 1):
            yaw0, phi0 = yaw, phi
    heading[0], heading[1] = yaw0, phi0
    return 0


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
        self.qadr = mm.wheel_qpos.tolist()
        self.fq, self.fd = fq, mm.free_dof
        self.J = plant.robot.J
        self.rc = np.array([w.radius * math.cos(w.gamma) for w in plant.robot.wheels])
        K = n_steps
        self.normal = np.empty((K, N))
        self.slip = np.empty((K, N))
        self.height = np.empty(K)
        self.tilt = np.empty(K)
        W = mujoco.mjtWarning
        self._bad = [W.mjWARN_BADQACC, W.mjWARN_BADQPOS, W.mjWARN_BADQVEL, W.mjWARN_BADCTRL]
        self._step = physics_step_function()
        self._loop = compiled(physics_ticks)
        # Exactly these classes: a subclass may have a law of its own.
        self._law = (LAW_PID if type(ll) is PIDServo else
                     LAW_COMPUTED_TORQUE if type(ll) is ComputedTorque else LAW_GIVEN)
        # The arguments of the compiled loop, made once: views of MuJoCo's arrays (fixed
        # for the data's life), the laws' and the motors' constants and their state.
        self._qd = d.qvel[mm.wheel_dofs].copy()
        self._pid = np.zeros((1, 1))
        self._pid_state = np.zeros((3, N))
        self._pid_state[2] = self._qd  # the first period's derivative is zero
        self._has_d = False
        if isinstance(ll, PIDServo):
            self._pid, self._has_d = ll.constants(), ll.has_derivative
        I_ = C1 = ct_rows = M = np.zeros((1, 1))
        wc = kd = 1.0
        if isinstance(ll, ComputedTorque):
            I_, C1, ct_rows, M, wc = ll.constants()
            kd = ll.kd
        self._ct = (I_, C1, ct_rows, M, wc, kd)
        self._motor_c = self.motor.constants()
        self._current = np.zeros(N)
        self._acc = np.zeros((N, 5))
        self._volt = np.zeros(N)
        self._u = np.zeros(N)
        self._tau = np.zeros(N)
        self._scratch = np.zeros(2 * N)
        self._angles = np.empty((timing.ticks, N))
        self._heading = np.array([quat_yaw(d.qpos[fq + 3:fq + 7]), float(pose0[2])])
        self._qrefs = np.empty((timing.ticks, N))
        self._wheel_angles = [float(d.qpos[j]) for j in self.qadr]
        self.motor.reset()

    # ---------------------------------------------------------------- contacts
    def _step_contacts(self, steps: int) -> tuple[Array, Array]:
        """Mean normal force [N] and traction ratio of each wheel over the step; then zero.

        ``steps``: the physics steps the sums (:func:`accumulate_contacts`) ran
        over. The ratio is the step's tangential impulse over ``mu`` times its
        normal impulse: MuJoCo's convex contact model makes a sliding contact
        chatter in the normal direction (slip can only start with some normal
        motion), so single-step forces of a slipping wheel are impulsive; their
        sums over a guidance step obey Coulomb's law. ``inf`` for a wheel whose
        mean normal force over the step is at most :data:`_NO_LOAD` (lifted).
        """
        acc = self._acc
        normal = acc[:, 0] / steps
        tang = np.sqrt(acc[:, 2] * acc[:, 2] + acc[:, 3] * acc[:, 3] + acc[:, 4] * acc[:, 4])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(normal > _NO_LOAD, tang / acc[:, 1], math.inf)
        acc.fill(0.0)
        return normal, ratio

    # ------------------------------------------------------------------- run
    def advance(self, k: int, qdot_cmd: Array) -> None:
        self.measured[k] = self._k_measured
        d = self.d
        qvel, qpos = d.qvel, d.qpos
        fq = self.fq
        t = k * self.dt
        # MuJoCo's warnings become this run's error (not MUJOCO_LOG.TXT in the cwd).
        with mujoco_warnings() as heard:
            try:
                self._physics_ticks(k, t, qdot_cmd)
            except SimulationError as error:
                if heard:
                    raise SimulationError(f"{error} [MuJoCo: {heard[0].strip()}]") from None
                raise
        if not math.isfinite(float(np.sum(qpos))) or not math.isfinite(float(np.sum(qvel))):
            raise SimulationError(f"mujoco plant: the state became non-finite at t = "
                                  f"{t + self.dt:.4g} s; lower [contact] timestep")
        last = self.between[k, -1]
        pose = (float(last[0]), float(last[1]), float(last[2]))
        self.sensor.end_step(pose)
        self.pose = pose
        yaw = float(self._heading[0])
        c, s = math.cos(yaw), math.sin(yaw)
        v = qvel[self.fd:self.fd + 3]
        quat = qpos[fq + 3:fq + 7]
        w_, x_, y_, z_ = (float(a) for a in quat)
        wz_row = (2.0 * (x_ * z_ - w_ * y_), 2.0 * (y_ * z_ + w_ * x_),
                  1.0 - 2.0 * (x_ * x_ + y_ * y_))
        om = qvel[self.fd + 3:self.fd + 6]
        w = float(wz_row[0] * om[0] + wz_row[1] * om[1] + wz_row[2] * om[2])
        vx, vy = float(c * v[0] + s * v[1]), float(-s * v[0] + c * v[1])
        self.twist = (vx, vy, w)
        qdot = self._qd.copy()
        self.qdot = qdot
        self.slip[k] = self.rc * (self.J @ np.array(self.twist) - qdot)
        self.voltage[k] = self._volt
        self.current[k] = self._current
        self.torque[k] = self._tau
        normal, ratio = self._step_contacts(self.ticks * self.substeps)
        self.ratio[k] = ratio
        self.normal[k] = normal
        self.height[k] = float(qpos[fq + 2])
        self.tilt[k] = math.acos(max(-1.0, min(1.0, wz_row[2])))

    def _physics_ticks(self, k: int, t: float, qdot_cmd: Array) -> None:
        """Guidance step ``k``: its low-level periods through :func:`physics_ticks`.

        The compiled laws run inside; any other low-level loop is called here
        once per period, each period a call of :func:`physics_ticks`. Then the
        pose sensor's periods, when it needs them.
        """
        qrefs = self._qrefs
        late = None if self.setpoints is None else self.setpoints.step(k, qdot_cmd.tolist())
        if late is None:
            qrefs[:] = qdot_cmd
        else:
            qrefs[:] = late
        between = self.between[k]
        per_tick = self.sensor.per_tick
        if self._law == LAW_GIVEN:
            ll, zeros, qd = self.ll, self.zeros, self._qd
            for j in range(self.ticks):
                volt = ll.voltage(qrefs[j].tolist(), zeros, qd.tolist())
                self._volt[:] = volt
                self._run_loop(t + j * self.Ts, qrefs[j:j + 1], between[j:j + 1],
                               self._angles[j:j + 1], per_tick, j == self.ticks - 1)
        else:
            self._run_loop(t, qrefs, between, self._angles, per_tick, True)
        if per_tick:
            sensor = self.sensor
            odometry = sensor.odometry
            old = self._wheel_angles
            for j in range(self.ticks):
                inc = self.zeros
                if odometry:
                    new = self._angles[j].tolist()
                    inc = [a - b for a, b in zip(new, old, strict=True)]
                    old = new
                p = between[j]
                sensor.tick((float(p[0]), float(p[1]), float(p[2])), inc)
            self._wheel_angles = old

    def _run_loop(self, t: float, qrefs: Array, between: Array, angles: Array,
                  per_tick: bool, keep: bool) -> None:
        """One call of :func:`physics_ticks` over the periods of ``qrefs`` from ``t``; its
        failures as errors."""
        d = self.d
        status = self._loop(
            self._step, self.m._address, d._address, self._law, qrefs, d.qvel, d.qpos,
            d.qfrc_applied, d.sensordata, self.mm.wheel_dofs, self.mm.wheel_qpos, self.fq,
            self.substeps, self._pid, self._pid_state, self._has_d, *self._ct, self._scratch,
            self._motor_c, self.motor.quasi_static, self._current, self.mm.contact_sensors,
            self.mm.wheel_mu, self._acc, self._qd, self._volt, self._u, self._tau, between,
            angles, self._heading, per_tick, keep)
        Ts = self.Ts
        if status > 0:
            check_voltage(self._volt, self.ll, t + (status - 1) * Ts)
        if status < 0:
            raise SimulationError(
                f"mujoco plant: at t = {t + (-status - 1) * Ts:.4g} s a wheel has more contacts "
                f"than its contact sensor reports ({self.mm.source} model); give its geoms "
                "simpler shapes")
        warning = d.warning
        if any(warning[w].number for w in self._bad):
            raise SimulationError(
                f"mujoco plant: MuJoCo found the state or the accelerations non-finite between "
                f"t = {t:.4g} s and {t + qrefs.shape[0] * Ts:.4g} s (an unstable simulation, "
                "which MuJoCo answers by resetting its state): lower [contact] timestep or "
                "soften the contact (time_constant)")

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
