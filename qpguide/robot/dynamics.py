"""Rigid body plus DC motors: the dynamic plant, one implementation for every use.

Body-frame equations for any number of wheels N (docs/method.md section 6, eqs. (11)-(12)
with the centre of mass at ``d = (dx, dy)`` from the reference point ``c``)::

    (Mb + J' Iw J) xidot + Cb(w) xi = J' (tau - tau_f(qdot)),       qdot = J xi

    Mb = [[m, 0, -m dy], [0, m, m dx], [-m dy, m dx, Jz + m |d|^2]]
    Cb(w) = m w [[0, -1, -dx], [1, 0, -dy], [dx, dy, 0]]            (skew-symmetric)
    tau_f(qdot) = F qdot + Fc tanh(qdot / coulomb_speed)

with ``xi = (vx, vy, w)`` the body twist of ``c``, ``Iw = diag(spin inertia + G^2 Jm)``,
``F`` the diagonal viscous friction, ``Jz`` the yaw inertia about the centre of mass.
``Cb(w) xi`` (the method's ``m w [-vy, vx, 0]'`` for ``d = 0``) does no work, so with
``tau = 0`` and no friction the kinetic energy ``1/2 xi' (Mb + J' Iw J) xi`` is conserved.
The pose obeys ``(xdot, ydot) = R(phi) (vx, vy)``, ``phidot = w``.

Joint-space form, for N = 3 (``J`` invertible)::

    I qddot + (C(w) + F) qdot + Fc tanh(qdot / coulomb_speed) = tau
    I = Iw + J^-T Mb J^-1    (positive definite, constant)
    C(w) = J^-T Cb(w) J^-1   (skew-symmetric, linear in the yaw rate)

For N > 3 the wheel speeds of a rigid chassis on non-slipping wheels lie in ``range(J)``:
with ``J+ = (J'J)^-1 J'``, ``I = Iw + J+' Mb J+`` and ``C(w) = J+' Cb(w) J+`` the equations
hold projected onto ``range(J)`` (a torque in ``null(J')`` only loads the rollers against
each other), solved as ``qddot = J (J' I J)^-1 J' (tau - C(w) qdot - tau_f)``.

State of :func:`body_dynamics`: ``x = (x, y, phi, vx, vy, w[, i_1..i_N])`` (currents only
for inductive motors), input ``u`` = N terminal voltages [V]. The equations are written
once (:func:`_evaluate`) against :mod:`qpguide.robot.backends`: numpy gives the reference
functions, CasADi :func:`casadi_dynamics` and :func:`casadi_plant_step` (the simulator's
integrator).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eigh

from qpguide import validate
from qpguide.errors import ModelError, SizeLimitError
from qpguide.robot import motor as motor_eqs
from qpguide.robot.backends import NUMPY, Ops, casadi_ops
from qpguide.robot.dynparams import GRAVITY, DynamicsParams
from qpguide.robot.model import Robot

__all__ = ["DynamicModel", "dynamic_model", "MOTOR_MODELS", "SETTLED_FRACTION",
           "plant_motor_model", "rigid_body_dynamics", "body_dynamics",
           "joint_space_matrices", "body_coriolis", "friction_torque",
           "traction", "Traction", "normal_load_change", "casadi_dynamics", "casadi_plant_step",
           "plant_substeps", "MAX_SUBSTEPS"]

Array = NDArray[np.float64]

MOTOR_MODELS = ("inductive", "quasi_static")
"""Motor models: with the armature inductance as a state, or ``L = 0``."""

SETTLED_FRACTION = 0.25
"""Default motor model of the motor-driven plants: quasi-static when ``L / R`` is at most
this fraction of the low-level period (the current then settles to within
``exp(-4) = 2 %`` inside every period, so the loop cannot see the inductance), inductive
otherwise (:func:`plant_motor_model`)."""


def plant_motor_model(params: DynamicsParams, period: float, motor: str | None = None) -> str:
    """The motor model a motor-driven plant runs at low-level period ``period`` [s]:
    ``motor`` (the plant's option) if given, else by :data:`SETTLED_FRACTION`. The ``"pid"``
    gains are designed on this model, so ``qpguide check-model`` and a run's record agree.
    """
    if motor is not None:
        return validate.choice("motor", motor, MOTOR_MODELS)
    tau_e = params.motor.electrical_time_constant
    return "quasi_static" if float(tau_e.max()) <= SETTLED_FRACTION * period else "inductive"


MAX_SUBSTEPS = 2000
"""Most RK4 substeps per low-level period :func:`plant_substeps` accepts: the CasADi step
is unrolled over them. More means a time constant far below the period (a parameter out
of scale, or a slow low-level rate): :class:`~qpguide.errors.SizeLimitError` naming it."""

_LOAD_FLOOR = 1e-9
"""A normal load at or below this [N] is a lifted wheel: traction ratio ``inf``."""


@dataclass(frozen=True, eq=False)
class DynamicModel:
    """The plant's constant matrices (:func:`dynamic_model`), read-only.

    Attributes
    ----------
    robot : Robot
    params : DynamicsParams
    motor_model : {"inductive", "quasi_static"}
    J, J_pinv : (N, 3), (3, N) arrays
        ``qdot = J xi`` and its least-squares inverse.
    Mb : (3, 3) array
        Chassis mass matrix about ``c`` in body coordinates.
    Iw : (N,) array
        Wheel spin inertia including the reflected rotor [kg m^2].
    M_total, M_total_inv : (3, 3) arrays
        ``Mb + J' Iw J`` and its inverse.
    load_static : (N,) array
        Normal loads at rest [N].
    load_transfer : (N, 2) array
        Change of the normal loads per body-frame acceleration of the
        centre of mass [N / (m/s^2)] (zero when ``com_height = 0``).
    force_per_torque : (N,) array
        ``|J_l[h]| = 1 / (rho_h |cos gamma_h|)``: ground force per unit of
        unbalanced wheel torque [1/m].
    """

    robot: Robot
    params: DynamicsParams
    motor_model: str
    J: Array
    J_pinv: Array
    Mb: Array
    Iw: Array
    M_total: Array
    M_total_inv: Array
    load_static: Array
    load_transfer: Array
    force_per_torque: Array

    @property
    def n_wheels(self) -> int:
        return int(self.J.shape[0])

    @property
    def quasi_static(self) -> bool:
        return self.motor_model == "quasi_static"

    @property
    def n_states(self) -> int:
        """6, plus N currents for inductive motors."""
        return 6 if self.quasi_static else 6 + self.n_wheels


def dynamic_model(robot: Robot, params: DynamicsParams | None = None, *,
                  motor_model: str | None = None) -> DynamicModel:
    """Precompute the plant of a regular ``robot``.

    Parameters
    ----------
    robot : Robot
    params : DynamicsParams, optional
        Default: the robot's ``[dynamics]`` section (:meth:`Robot.require_dynamics`).
    motor_model : {"inductive", "quasi_static"}, optional
        Default: inductive if the motors have an inductance, else quasi-static.

    Raises
    ------
    ModelError
        Missing parameters or parameters for another number of wheels, an inductive model
        of motors without inductance, or a centre of mass outside the support polygon.
    """
    robot.require_regular()
    p = robot.require_dynamics(params)
    if motor_model is None:
        motor_model = "quasi_static" if p.motor.quasi_static else "inductive"
    validate.choice("motor_model", motor_model, MOTOR_MODELS)
    if motor_model == "inductive" and np.any(p.motor.inductance <= 0):
        raise ModelError(f"{p.source}: field 'dynamics.motor.inductance': is 0, so the "
                         "inductive motor model is undefined (use motor='quasi_static' or "
                         "give the inductance)")
    J = np.array(robot.J, dtype=float)
    Jp = np.array(robot.J_pinv, dtype=float)
    m = p.mass
    dx, dy = (float(v) for v in p.com_offset)
    Mb = np.array([[m, 0.0, -m * dy],
                   [0.0, m, m * dx],
                   [-m * dy, m * dx, p.yaw_inertia + m * (dx * dx + dy * dy)]])
    Iw = np.array(p.wheel_inertia, dtype=float)
    Mt = Mb + J.T @ (Iw[:, None] * J)
    Mt_inv = _inverse_mass(Mt, p.source)
    # Normal loads: sum N_h = m g and sum N_h (b_h - d) = -h m a_com (moments about the
    # centre of mass of a chassis that neither pitches nor rolls); least norm for N > 3.
    b = np.array([w.position for w in robot.wheels], dtype=float)
    A = np.vstack([np.ones(robot.n_wheels), b[:, 0] - dx, b[:, 1] - dy])
    try:
        Ap = np.linalg.pinv(A)
    except np.linalg.LinAlgError:  # non-finite positions cannot pass the loaders; be safe
        raise ModelError(f"{p.source}: field 'dynamics.com_offset': the normal loads cannot "
                         "be computed from the wheel positions and the centre of mass (check "
                         "both)") from None
    load_static = Ap @ np.array([m * GRAVITY, 0.0, 0.0])
    if np.any(load_static <= 0):
        raise ModelError(
            f"{p.source}: field 'dynamics.com_offset': the centre of mass "
            f"{p.com_offset.tolist()} m leaves a wheel without load at rest (normal loads "
            f"{np.round(load_static, 3).tolist()} N); put it inside the wheels' polygon")
    load_transfer = -p.com_height * m * Ap[:, 1:3]
    fpt = np.linalg.norm(J[:, :2], axis=1)
    arrays = (J, Jp, Mb, Iw, Mt, Mt_inv, load_static, load_transfer, fpt)
    for a in arrays:
        a.setflags(write=False)
    return DynamicModel(robot=robot, params=p, motor_model=motor_model, J=J, J_pinv=Jp, Mb=Mb,
                        Iw=Iw, M_total=Mt, M_total_inv=Mt_inv, load_static=load_static,
                        load_transfer=load_transfer, force_per_torque=fpt)


def _inverse_mass(Mt: Array, source: str) -> Array:
    """``Mt^-1``, or a :class:`ModelError` naming the mass and inertias if it is singular."""
    finite = bool(np.all(np.isfinite(Mt)))
    eig = np.linalg.eigvalsh(Mt).tolist() if finite else "non-finite"
    bad = ModelError(
        f"{source}: fields 'dynamics.mass', 'dynamics.yaw_inertia', "
        "'dynamics.wheel.spin_inertia': the chassis mass matrix Mb + J' Iw J is singular or "
        f"ill-conditioned (eigenvalues {eig}); give a mass and inertias of comparable scale "
        "(kg, kg m^2)")
    if not finite:
        raise bad
    try:
        if np.linalg.cond(Mt) > 1e12:
            raise bad
        inv: Array = np.asarray(np.linalg.inv(Mt), dtype=float)
    except np.linalg.LinAlgError:
        raise bad from None
    if not np.all(np.isfinite(inv)):
        raise bad
    return inv


# ----------------------------------------------------------------------------------------
# The equations, once, for both backends.

def friction_torque(qdot: Any, model: DynamicModel, ops: Ops = NUMPY) -> Any:
    """``tau_f = F qdot + Fc tanh(qdot / coulomb_speed)`` at the wheel axles [N m]."""
    w = model.params.wheel
    return (ops.const(w.viscous_friction) * qdot
            + ops.const(w.coulomb_friction) * ops.tanh(qdot / model.params.coulomb_speed))


def _coriolis_force(xi: Any, model: DynamicModel, ops: Ops) -> Any:
    """``Cb(w) xi = m w [-vy - w dx, vx - w dy, vx dx + vy dy]``."""
    vx, vy, w = xi[0], xi[1], xi[2]
    m = model.params.mass
    dx, dy = (float(v) for v in model.params.com_offset)
    mw = m * w
    return ops.vcat([mw * (-vy - w * dx), mw * (vx - w * dy), mw * (vx * dx + vy * dy)])


def _pose_rate(phi: Any, xi: Any, ops: Ops) -> Any:
    """``(xdot, ydot) = R(phi) (vx, vy)``, ``phidot = w``."""
    c, s = ops.cos(phi), ops.sin(phi)
    return ops.vcat([c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[2]])


def _rigid_body(x: Any, tau: Any, model: DynamicModel, ops: Ops) -> tuple[Any, Any, Any]:
    """Pose rate, twist rate and wheel speeds under wheel torques ``tau``."""
    xi = x[3:6]
    J = ops.const(model.J)
    qd = ops.mtimes(J, xi)
    gen = ops.mtimes(ops.const(model.J.T), tau - friction_torque(qd, model, ops))
    xidot = ops.mtimes(ops.const(model.M_total_inv), gen - _coriolis_force(xi, model, ops))
    return _pose_rate(x[2], xi, ops), xidot, qd


def _evaluate(x: Any, u: Any, model: DynamicModel, ops: Ops, *,
              applied: bool = False) -> dict[str, Any]:
    """Every quantity of the motor-driven plant at state ``x`` and voltages ``u``.

    ``applied``: ``u`` is already clipped to the supply (:mod:`qpguide.robot.motor`).
    """
    mp = model.params.motor
    n = model.n_wheels
    qd = ops.mtimes(ops.const(model.J), x[3:6])
    if model.quasi_static:
        i = motor_eqs.quasi_static_current(u, qd, mp, ops, applied=applied)
        parts: list[Any] = []
    else:
        i = x[6:6 + n]
        parts = [motor_eqs.current_derivative(i, u, qd, mp, ops, applied=applied)]
    tau = motor_eqs.wheel_torque(i, mp, ops)
    posedot, xidot, qd = _rigid_body(x, tau, model, ops)
    return {"xdot": ops.vcat([posedot, xidot, *parts]), "xidot": xidot, "qdot": qd,
            "current": i, "torque": tau}


def normal_load_change(ground_torque: Any, model: DynamicModel, ops: Ops = NUMPY) -> Any:
    """Change of the wheels' normal loads [N] under the ground torques ``v`` [N m], ``(N,)``
    or ``(N, k)`` column by column: ``load_transfer (J_l' v / m)``."""
    a = ops.mtimes(ops.const(model.J[:, :2].T), ground_torque) / model.params.mass
    return ops.mtimes(ops.const(model.load_transfer), a)


def _traction(terms: dict[str, Any], model: DynamicModel, ops: Ops) -> tuple[Any, Any, Any]:
    """Ground force per wheel, normal loads and their ratio to ``mu`` times the load.

    The force on wheel ``h`` is ``f_h = v_h J_l[h]`` along its roller axis, with
    ``v = tau - tau_f - Iw qddot`` the torque it passes to the ground.
    """
    J = ops.const(model.J)
    qdd = ops.mtimes(J, terms["xidot"])
    v = (terms["torque"] - friction_torque(terms["qdot"], model, ops)
         - ops.const(model.Iw) * qdd)
    force = ops.fabs(v) * ops.const(model.force_per_torque)
    load = ops.const(model.load_static) + normal_load_change(v, model, ops)
    limit = model.params.mu * ops.fmax(load, _LOAD_FLOOR)
    ratio = ops.where(load > _LOAD_FLOOR, force / limit, math.inf)
    return force, load, ratio


# ----------------------------------------------------------------------------------------
# numpy: the reference functions, (t, x, u, params) convention.

def rigid_body_dynamics(t: float, x: ArrayLike, u: ArrayLike, params: DynamicModel) -> Array:
    """State rate of the rigid body alone, ``x = (x, y, phi, vx, vy, w)`` [m, m, rad, m/s,
    m/s, rad/s], under wheel torques ``u`` [N m] (time-invariant: ``t`` is unused)."""
    xa = np.asarray(x, dtype=float)
    posedot, xidot, _ = _rigid_body(xa, np.asarray(u, dtype=float), params, NUMPY)
    return np.concatenate([posedot, xidot])


def body_dynamics(t: float, x: ArrayLike, u: ArrayLike, params: DynamicModel) -> Array:
    """State rate of the motor-driven plant, body-frame form: ``x`` holds the pose, the body
    twist and (inductive motors) the armature currents [A], ``u`` the terminal voltages [V]
    (clipped to the supply)."""
    terms = _evaluate(np.asarray(x, dtype=float), np.asarray(u, dtype=float), params, NUMPY)
    return np.asarray(terms["xdot"])


class Traction(NamedTuple):
    """Ground contact of each wheel (:func:`traction`): the demanded ground force [N], the
    normal load [N] and ``force / (mu normal_load)`` (above 1 the wheel would slip; ``inf``
    for a lifted wheel)."""

    force: Array
    normal_load: Array
    ratio: Array


def traction(t: float, x: ArrayLike, u: ArrayLike, params: DynamicModel) -> Traction:
    """Demanded ground force per wheel against the friction limit ``mu N_h``."""
    terms = _evaluate(np.asarray(x, dtype=float), np.asarray(u, dtype=float), params, NUMPY)
    f, n, r = _traction(terms, params, NUMPY)
    return Traction(np.asarray(f), np.asarray(n), np.asarray(r))


def body_coriolis(model: DynamicModel, w: float) -> Array:
    """``Cb(w)`` (3, 3), skew-symmetric."""
    dx, dy = (float(v) for v in model.params.com_offset)
    return model.params.mass * w * np.array([[0.0, -1.0, -dx], [1.0, 0.0, -dy],
                                             [dx, dy, 0.0]])


def joint_space_matrices(model: DynamicModel, w: float) -> tuple[Array, Array]:
    """``I = Iw + J+' Mb J+`` (N, N) and ``C(w) = J+' Cb(w) J+`` (N, N) of the joint-space
    form (``J+ = J^-1`` for N = 3)."""
    Jp = model.J_pinv
    inertia = np.diag(model.Iw) + Jp.T @ model.Mb @ Jp
    return inertia, Jp.T @ body_coriolis(model, w) @ Jp


# ----------------------------------------------------------------------------------------
# CasADi: generated from the same equations.

def casadi_dynamics(model: DynamicModel) -> Any:
    """``casadi.Function("body_dynamics", [x, u], [xdot])`` of :func:`body_dynamics` (SX)."""
    ops = casadi_ops()
    ca = ops.ca
    x = ca.SX.sym("x", model.n_states)
    u = ca.SX.sym("u", model.n_wheels)
    return ca.Function("body_dynamics", [x, u], [_evaluate(x, u, model, ops)["xdot"]],
                       ["x", "u"], ["xdot"])


def plant_substeps(model: DynamicModel, period: float) -> int:
    """Fixed RK4 substeps per low-level period, suited to the plant's fastest mode.

    The step is at most half the electrical time constant ``L / R`` (inductive
    motors; RK4 is stable to ``|lambda h| < 2.78``) and at most the smallest
    modal inertia (generalised eigenvalue of ``(J' I J, J' J)``, the modes in
    ``range(J)``) over the largest per-wheel damping (back-EMF, viscous and
    regularised Coulomb friction).
    """
    validate.positive("period", period, "s")
    p = model.params
    mp = p.motor
    src = p.source
    with np.errstate(all="ignore"):
        damping = (mp.torque_gain * mp.emf_gain / mp.resistance + p.wheel.viscous_friction
                   + p.wheel.coulomb_friction / p.coulomb_speed)
    J = model.J
    try:
        lam_min = float(eigh(model.M_total, J.T @ J, eigvals_only=True).min())
    except (np.linalg.LinAlgError, ValueError):
        lam_min = math.nan
    if not (math.isfinite(lam_min) and lam_min > 0):
        raise ModelError(f"{src}: fields 'dynamics.mass', 'dynamics.yaw_inertia', "
                         "'dynamics.wheel.spin_inertia': the smallest modal inertia of the "
                         f"wheels is {lam_min:.3g} kg m^2, not > 0; give positive inertias")
    d_max = float(damping.max())
    if not math.isfinite(d_max):
        raise ModelError(f"{src}: fields 'dynamics.wheel.viscous_friction', "
                         "'dynamics.wheel.coulomb_friction', 'dynamics.coulomb_speed', "
                         "'dynamics.motor': the wheel damping overflows; check their scale")
    # The fastest mechanical rate d_max / lam_min; a wheel without any damping has none.
    h = math.inf if d_max <= 0 else lam_min / d_max
    cause = ("the mechanical time constant (modal inertia / damping: back-EMF kt ke G^2 eta / R, "
             "'dynamics.wheel.viscous_friction', 'dynamics.wheel.coulomb_friction' / "
             "'dynamics.coulomb_speed')")
    if not model.quasi_static:
        h_el = 0.5 * float(mp.electrical_time_constant.min())
        if h_el < h:
            h, cause = h_el, ("the electrical time constant L / R ('dynamics.motor.inductance' "
                              "over 'dynamics.motor.resistance')")
    ratio = period / h if h > 0 else math.inf
    if not ratio <= MAX_SUBSTEPS:
        raise SizeLimitError(
            f"{src}: the plant needs {ratio:.3g} RK4 substeps per low-level period "
            f"{period:.3g} s, more than MAX_SUBSTEPS = {MAX_SUBSTEPS}: {cause} is {h:.3g} s. "
            "Check those parameters (units!), raise 'dynamics.lowlevel.rate', or use "
            "motor='quasi_static' if the electrical time constant is the cause")
    return max(1, math.ceil(ratio - 1e-9))


def casadi_plant_step(model: DynamicModel, period: float, substeps: int | None = None, *,
                      compiled: bool = False) -> Any:
    """One low-level period of the plant under a held voltage, as a CasADi function.

    ``plant_step(x, u, peak) -> (x_next, aux, peak_next)``: ``substeps``
    classical RK4 steps of :func:`body_dynamics` (inductive currents clipped
    to the driver limit after each); ``aux = [qdot, current, torque]`` (3N)
    at the end of the period; ``peak_next = max(peak, r_start, r_end)`` per
    wheel, with ``r`` the traction ratio of :func:`traction` at the start and
    the end of the period (a running maximum the simulator resets).

    Parameters
    ----------
    model : DynamicModel
    period : float
        Low-level period [s] (the voltage is held over it).
    substeps : int, optional
        Default :func:`plant_substeps`.
    compiled : bool
        Compile generated C with the system C compiler (CasADi's ``jit``);
        ``RuntimeError`` if no compiler works.
    """
    ops = casadi_ops()
    ca = ops.ca
    n_sub = (plant_substeps(model, period) if substeps is None
             else validate.integer("substeps", substeps, minimum=1))
    if n_sub > MAX_SUBSTEPS:
        raise SizeLimitError(f"substeps: {n_sub} RK4 substeps per period exceed MAX_SUBSTEPS = "
                             f"{MAX_SUBSTEPS} (the CasADi step is unrolled over them); give "
                             "fewer or raise the low-level rate")
    h = period / n_sub
    n = model.n_wheels
    x0 = ca.SX.sym("x", model.n_states)
    u = ca.SX.sym("u", n)
    peak = ca.SX.sym("peak", n)
    v = ca.SX.sym("v", n)
    f = ca.Function("f", [x0, v], [_evaluate(x0, v, model, ops, applied=True)["xdot"]])
    ua = motor_eqs.applied_voltage(u, model.params.motor, ops)  # once per period, held
    xk = x0
    for _ in range(n_sub):
        k1 = f(xk, ua)
        k2 = f(xk + 0.5 * h * k1, ua)
        k3 = f(xk + 0.5 * h * k2, ua)
        k4 = f(xk + h * k3, ua)
        xk = xk + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if not model.quasi_static:
            xk = ca.vertcat(xk[:6], motor_eqs.limit_current(xk[6:6 + n], model.params.motor,
                                                            ops))
    start = _evaluate(x0, ua, model, ops, applied=True)
    end = _evaluate(xk, ua, model, ops, applied=True)
    _, _, r0 = _traction(start, model, ops)
    _, _, r1 = _traction(end, model, ops)
    aux = ca.vertcat(end["qdot"], end["current"], end["torque"])
    opts: dict[str, Any] = {}
    if compiled:
        # The C source and the shared object go to the temporary folder: in the current
        # one they would stay behind whenever a process ends without destroying them.
        opts = {"jit": True, "compiler": "shell",
                "jit_options": {"flags": ["-O1"], "verbose": False,
                                "directory": tempfile.gettempdir() + os.sep}}
    return ca.Function("plant_step", [x0, u, peak], [xk, aux, ca.fmax(peak, ca.fmax(r0, r1))],
                       ["x", "u", "peak"], ["x_next", "aux", "peak_next"], opts)
