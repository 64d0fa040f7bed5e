"""The contact-physics plant on MuJoCo (``docs/user-guide/plants.md``).

The robot of :mod:`.mujoco_model` runs behind the motors and low-level loops of
:mod:`.motor_driven`. :func:`physics_ticks` (numba, one call per guidance step) computes
what a Python formulation would, operation for operation, except the slip's ``J xi``,
summed in wheel order (``tests/test_mujoco.py``).

Result (``t_{k+1}`` values): ``pose``, body ``twist`` (yaw-frame velocity of ``c``, vertical
angular velocity), ``qdot``. ``signals`` per guidance step: ``voltage`` [V], ``current``
[A], ``torque`` [N m], ``slip`` [m/s], ``traction_ratio`` (``inf`` without contact over
the whole step), ``normal_force`` [N] (its mean over the step), ``height`` [m], ``tilt``
[rad], ``pose_measured``; ``meta`` adds the peaks. The ratio is of impulses over a step,
not forces of a physics step: MuJoCo's convex contact model makes a sliding roller
chatter, its normal force alternating between zero and a multiple of its load, while its
impulse over a guidance step obeys Coulomb's law.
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
    CONTACT_SLOT,
    MujocoModel,
    build_model,
    mujoco_warnings,
    physics_step_function,
    quat_mul,
    quat_yaw,
    struct_address,
    yaw_quat,
)
from qpguide.tasks import wrap_angle
from qpguide.util.jit import compiled, kernel

__all__ = ["MujocoPlant", "SLIPPING_RATIO", "MAX_PHYSICS_STEPS", "physics_ticks",
           "accumulate_contacts", "step_record", "work_views", "work_size", "LAW_GIVEN",
           "LAW_PID", "LAW_COMPUTED_TORQUE", "RECORD_COLUMNS"]

MAX_PHYSICS_STEPS = 20_000
"""Most MuJoCo steps per guidance step (about a second of computing); more is a
``[contact] timestep`` far below the guidance period (:class:`~qpguide.errors.SizeLimitError`)."""

Array = NDArray[np.float64]

SLIPPING_RATIO = 1.0 - 1e-3
"""The MuJoCo plant's slip rule: a wheel slips (``traction_exceeded``) where its traction
ratio is at least this; Coulomb's law caps it at 1, which a sliding contact meets to within
the solver's tolerance."""

_NO_LOAD = 1e-9
"""A wheel whose normal force is at or below this [N] has lost contact."""


LAW_GIVEN, LAW_PID, LAW_COMPUTED_TORQUE = 0, 1, 2
"""Who makes the voltages in :func:`physics_ticks`: the caller (any low-level loop, one
period per call), the PID law or the computed-torque law (compiled)."""


STOP_NONE, STOP_VOLTAGE, STOP_CONTACTS, STOP_UNSTABLE = 0, 1, 2, 3
"""Why :func:`physics_ticks` returned."""


def work_size(n: int) -> int:
    """Floats of the work buffer of :func:`work_views` for ``n`` wheels."""
    return n * (8 + 3 + n + n + 3 + 5 + 7 + 3 + 5 + 7 + 2) + 4


@kernel
def work_views(work: Array, n: int) -> tuple[Array, ...]:
    """The arrays of a run in one buffer of :func:`work_size` floats: the PID constants
    and state, the computed-torque and motor constants, ``J``, the contact impulse sums,
    the per-wheel vectors ``current, qd, volt, u, tau, wheel_mu, rc``, scratch and a tail
    of ``(yaw, phi)`` of the last kept pose and ``wc, kd``."""
    o = 0
    P = work[o:o + 8 * n].reshape((n, 8))
    o += 8 * n
    pid_state = work[o:o + 3 * n].reshape((3, n))
    o += 3 * n
    I = work[o:o + n * n].reshape((n, n))
    o += n * n
    C1 = work[o:o + n * n].reshape((n, n))
    o += n * n
    ct_rows = work[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    M = work[o:o + 5 * n].reshape((n, 5))
    o += 5 * n
    C = work[o:o + 7 * n].reshape((n, 7))
    o += 7 * n
    J = work[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    acc = work[o:o + 5 * n].reshape((n, 5))
    o += 5 * n
    vec = work[o:o + 7 * n].reshape((7, n))
    o += 7 * n
    scratch = work[o:o + 2 * n]
    o += 2 * n
    tail = work[o:o + 4]
    return (P, pid_state, I, C1, ct_rows, M, C, J, acc, vec[0], vec[1], vec[2], vec[3],
            vec[4], vec[5], vec[6], scratch, tail)


RECORD_COLUMNS = ("voltage", "current", "torque", "traction_ratio", "normal_force", "slip")
"""Per guidance step, the plant's row of signals: these, ``n`` values each, then the twist
(3), ``height`` and ``tilt`` (:func:`step_record`)."""


@kernel
def accumulate_contacts(sensordata: Array, sensors: Any, wheel_mu: Array, acc: Array) -> bool:
    """Add this physics step's contact forces of each wheel to the step's impulse sums.

    Into ``acc[h]``: the normal force, ``mu`` times it and the world-frame tangential
    force ``f1 t1 + f2 t2``, ``t2 = n x t1`` (elliptic cones, :func:`.build_model`).
    ``False`` when a sensor's contacts filled its room (it may have dropped some).
    """
    for h in range(sensors.shape[0]):
        adr = sensors[h, 0]
        count = sensors[h, 1]
        mu = wheel_mu[h]
        for c in range(count):
            b = adr + c * CONTACT_SLOT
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
def step_record(work: Array, qvel: Array, qpos: Array, fq: int, fd: int, steps: int,
                out: Array) -> None:
    """The guidance step's signals over ``steps`` physics steps into ``out``
    (:data:`RECORD_COLUMNS`, module docstring); the impulse sums zeroed."""
    n = (out.shape[0] - 5) // 6
    (_, _, _, _, _, _, _, J, acc, current, qd, volt, _, tau, _, rc, _,
     tail) = work_views(work, n)
    yaw = tail[0]
    c, s = math.cos(yaw), math.sin(yaw)
    w_, x_, y_, z_ = qpos[fq + 3], qpos[fq + 4], qpos[fq + 5], qpos[fq + 6]
    r0, r1 = 2.0 * (x_ * z_ - w_ * y_), 2.0 * (y_ * z_ + w_ * x_)
    r2 = 1.0 - 2.0 * (x_ * x_ + y_ * y_)
    w = r0 * qvel[fd + 3] + r1 * qvel[fd + 4] + r2 * qvel[fd + 5]
    vx = c * qvel[fd] + s * qvel[fd + 1]
    vy = -s * qvel[fd] + c * qvel[fd + 1]
    for h in range(n):
        normal = acc[h, 0] / steps
        tang = math.sqrt(acc[h, 2] * acc[h, 2] + acc[h, 3] * acc[h, 3] + acc[h, 4] * acc[h, 4])
        out[h] = volt[h]
        out[n + h] = current[h]
        out[2 * n + h] = tau[h]
        out[3 * n + h] = tang / acc[h, 1] if normal > _NO_LOAD else math.inf
        out[4 * n + h] = normal
        out[5 * n + h] = rc[h] * (J[h, 0] * vx + J[h, 1] * vy + J[h, 2] * w - qd[h])
        for i in range(5):
            acc[h, i] = 0.0
    out[6 * n] = vx
    out[6 * n + 1] = vy
    out[6 * n + 2] = w
    out[6 * n + 3] = qpos[fq + 2]
    out[6 * n + 4] = math.acos(max(-1.0, min(1.0, r2)))


@kernel
def physics_ticks(step: Any, m: int, d: int, law: int, has_d: bool, quasi_static: bool,
                  qrefs: Array, qvel: Array, qpos: Array, qfrc: Array, sensordata: Array,
                  work: Array, index: Any, sensors: Any, warnings: Any, between: Array,
                  angles: Array, per_tick: bool, keep: bool, steps: int, record_steps: int,
                  out: Array) -> tuple[int, int]:
    """Low-level periods of a guidance step (rows of ``qrefs``): law, motors and MuJoCo
    steps, compiled.

    Per period: the voltages from ``law`` (:data:`LAW_GIVEN`: ``volt`` as given, one
    period), then ``steps`` physics steps of motor torques, ``mj_step`` (``step`` on the
    model and data addresses ``m``, ``d``) and :func:`accumulate_contacts`; then the wheel
    speeds, angles and planar pose ``between[j]``, its heading unwrapped from the last
    kept pose: kept every period with ``per_tick``, else only at the step's end with
    ``keep`` (an unwrap per period would move the last bits). With ``keep``, the step's
    signals (:func:`step_record` over ``record_steps``). ``index``: the wheel hinges'
    velocity and position addresses, the free joint's, then the warnings that mean an
    unstable state.

    Returns ``(STOP_NONE, rows)``, or ``(STOP_VOLTAGE | STOP_CONTACTS | STOP_UNSTABLE, j)``:
    the period it stopped at.
    """
    n = sensors.shape[0]
    (P, pid_state, I, C1, ct_rows, M, C, _, acc, current, qd, volt, u, tau, wheel_mu, _,
     scratch, tail) = work_views(work, n)
    fq, fd = index[2 * n], index[2 * n + 1]
    zeros = scratch[n:]
    yaw0, phi0 = tail[0], tail[1]
    rows = qrefs.shape[0]
    for j in range(rows):
        qref = qrefs[j]
        if law == LAW_PID:
            pid_voltage(qref, qd, pid_state[2], pid_state[0], pid_state[1], P, has_d, volt)
        elif law == LAW_COMPUTED_TORQUE:
            computed_torque_voltage(qref, zeros, qd, I, C1, ct_rows, M, tail[2], tail[3],
                                    scratch[:n], volt)
        total = 0.0
        for h in range(n):
            total += volt[h]
        if not math.isfinite(total):  # one float test per period; only then per wheel,
            for h in range(n):  # since finite voltages may sum to an overflow
                if not math.isfinite(volt[h]):
                    return STOP_VOLTAGE, j
        drive_applied(volt, C, u)
        for s_ in range(steps):
            if s_:
                for h in range(n):
                    qd[h] = qvel[index[h]]
            drive_torque(u, qd, current, C, quasi_static, tau)
            for h in range(n):
                qfrc[index[h]] = tau[h]
            step(m, d)
            if not accumulate_contacts(sensordata, sensors, wheel_mu, acc):
                return STOP_CONTACTS, j
        for w in index[2 * n + 2:]:
            if warnings[w]:
                return STOP_UNSTABLE, j
        for h in range(n):
            qd[h] = qvel[index[h]]
            angles[j, h] = qpos[index[n + h]]
        yaw = quat_yaw(qpos[fq + 3:fq + 7])
        phi = phi0 + wrap_angle(yaw - yaw0)
        between[j, 0] = qpos[fq]
        between[j, 1] = qpos[fq + 1]
        between[j, 2] = phi
        if per_tick or (keep and j == rows - 1):
            yaw0, phi0 = yaw, phi
    tail[0], tail[1] = yaw0, phi0
    if keep:
        step_record(work, qvel, qpos, fq, fd, record_steps, out)
    return STOP_NONE, rows


class _MujocoRun(MotorDrivenRun):
    def __init__(self, plant: MujocoPlant, pose0: tuple[float, float, float], dt: float,
                 n_steps: int, timing: LoopTiming, model: DynamicModel,
                 ll: LowLevelController, mm: MujocoModel, substeps: int) -> None:
        import mujoco

        super().__init__(plant, pose0, dt, n_steps, timing, ll)
        N = self.N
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
        self.fq = fq
        K = n_steps
        # One row of signals per guidance step (RECORD_COLUMNS), written by the compiled loop;
        # the signal arrays are views of it.
        self._record = np.zeros((K, 6 * N + 5))
        rec = self._record
        (self.voltage, self.current, self.torque, self.ratio, self.normal,
         self.slip) = (rec[:, i * N:(i + 1) * N] for i in range(6))
        self.height = rec[:, 6 * N + 3]
        self.tilt = rec[:, 6 * N + 4]
        W = mujoco.mjtWarning
        bad = [W.mjWARN_BADQACC, W.mjWARN_BADQPOS, W.mjWARN_BADQVEL, W.mjWARN_BADCTRL]
        self._step = physics_step_function()
        self._loop = compiled(physics_ticks)
        # Exactly these classes: a subclass may have a law of its own.
        self._law = (LAW_PID if type(ll) is PIDServo else
                     LAW_COMPUTED_TORQUE if type(ll) is ComputedTorque else LAW_GIVEN)
        self._work = np.zeros(work_size(N))
        (P, pid_state, I_, C1, ct_rows, M, C, J, _, _, qd, volt, _, _, wheel_mu, rc, _,
         tail) = work_views(self._work, N)
        self._qd, self._volt = qd, volt  # the wheel speeds and voltages the loop leaves
        qd[:] = d.qvel[mm.wheel_dofs]
        pid_state[2] = qd  # the first period's derivative is zero
        self._has_d = False
        if isinstance(ll, PIDServo):
            P[:] = ll.constants()
            self._has_d = ll.has_derivative
        if isinstance(ll, ComputedTorque):
            I_[:], C1[:], ct_rows[:], M[:], tail[2] = ll.constants()
            tail[3] = ll.kd
        C[:] = self.motor.constants()
        J[:] = plant.robot.J
        wheel_mu[:] = mm.wheel_mu
        rc[:] = [w.radius * math.cos(w.gamma) for w in plant.robot.wheels]
        tail[0], tail[1] = quat_yaw(d.qpos[fq + 3:fq + 7]), float(pose0[2])
        self._index = np.concatenate([mm.wheel_dofs, mm.wheel_qpos, [fq, mm.free_dof],
                                      [int(w) for w in bad]]).astype(np.int64)
        self._angles = np.empty((timing.ticks, N))
        self._qrefs = np.empty((timing.ticks, N))
        # The loop's other arguments, fixed for the run (MuJoCo's arrays are views of the
        # data's memory, which stays where it is for the data's life).
        self._fixed = (struct_address(self.m), struct_address(d), self._law, self._has_d,
                       self.motor.quasi_static)
        self._arrays = (d.qvel, d.qpos, d.qfrc_applied, d.sensordata, self._work, self._index,
                        mm.contact_sensors, d.warning.number)
        self._wheel_angles = d.qpos[mm.wheel_qpos].tolist()
        self.motor.reset()

    # ------------------------------------------------------------------- run
    def advance(self, k: int, qdot_cmd: Array) -> None:
        self.measured[k] = self._k_measured
        d = self.d
        t = k * self.dt
        # MuJoCo's warnings become this run's error (not MUJOCO_LOG.TXT in the cwd).
        with mujoco_warnings() as heard:
            try:
                self._physics_ticks(k, t, qdot_cmd)
            except SimulationError as error:
                if heard:
                    raise SimulationError(f"{error} [MuJoCo: {heard[0].strip()}]") from None
                raise
        if not math.isfinite(float(np.sum(d.qpos))) or not math.isfinite(float(np.sum(d.qvel))):
            raise SimulationError(f"mujoco plant: the state became non-finite at t = "
                                  f"{t + self.dt:.4g} s; lower [contact] timestep")
        last = self.between[k, -1]
        pose = (float(last[0]), float(last[1]), float(last[2]))
        self.sensor.end_step(pose)
        self.pose = pose
        N = self.N
        tw = self._record[k, 6 * N:6 * N + 3]
        self.twist = (float(tw[0]), float(tw[1]), float(tw[2]))
        self.qdot = self._qd.copy()

    def _physics_ticks(self, k: int, t: float, qdot_cmd: Array) -> None:
        """Guidance step ``k`` through :func:`physics_ticks` (a period a call for a law it
        does not compile), then the pose sensor's periods."""
        qrefs = self._qrefs
        late = None if self.setpoints is None else self.setpoints.step(k, qdot_cmd.tolist())
        if late is None:
            qrefs[:] = qdot_cmd
        else:
            qrefs[:] = late
        between = self.between[k]
        per_tick = self.sensor.per_tick
        out = self._record[k]
        if self._law == LAW_GIVEN:
            ll, zeros, qd, volt = self.ll, self.zeros, self._qd, self._volt
            for j in range(self.ticks):
                volt[:] = ll.voltage(qrefs[j].tolist(), zeros, qd.tolist())
                self._run_loop(t + j * self.Ts, qrefs[j:j + 1], between[j:j + 1],
                               self._angles[j:j + 1], per_tick, j == self.ticks - 1, out)
        else:
            self._run_loop(t, qrefs, between, self._angles, per_tick, True, out)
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
                  per_tick: bool, keep: bool, out: Array) -> None:
        """One call of :func:`physics_ticks` over the periods of ``qrefs`` from ``t``; its
        failures as errors."""
        stop, j = self._loop(self._step, *self._fixed, qrefs, *self._arrays, between, angles,
                             per_tick, keep, self.substeps, self.ticks * self.substeps, out)
        at = t + j * self.Ts
        if stop == STOP_VOLTAGE:
            check_voltage(self._volt, self.ll, at)
        elif stop == STOP_CONTACTS:
            raise SimulationError(
                f"mujoco plant: at t = {at:.4g} s a wheel has more contacts than its contact "
                f"sensor reports ({self.mm.source} model); give its geoms simpler shapes")
        elif stop == STOP_UNSTABLE:
            raise SimulationError(
                f"mujoco plant: MuJoCo found the state or the accelerations non-finite at "
                f"t = {at + self.Ts:.4g} s (an unstable simulation, which MuJoCo answers "
                "by resetting its state): lower [contact] timestep or soften the contact "
                "(time_constant)")

    def finish(self) -> tuple[dict[str, Any], dict[str, Array]]:
        for name in ("voltage", "current", "torque", "ratio", "normal", "slip", "height",
                     "tilt"):  # columns of the record: each signal its own array
            setattr(self, name, np.ascontiguousarray(getattr(self, name)))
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
    robot, lowlevel, **options
        As for :class:`~qpguide.sim.plants.motor_driven.MotorDrivenPlant`.
    floor_friction : float, optional
        The floor's friction coefficient [-], replacing the model file's
        (``[contact] floor_friction``, else ``dynamics.mu``); MuJoCo takes the larger of
        it and the rollers'. A user's MJCF keeps its own.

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
        """Physics steps per low-level period ``Ts`` [s] (an :class:`OptionError` unless whole)."""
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
