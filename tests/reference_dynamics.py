"""Independent reference formulations of the dynamic plant and the motors, for the tests.

The joint-space form of the plant (``qpguide/robot/dynamics.py`` module docstring), the
kinetic energy, the motor in the ``(t, x, u, params)`` convention, the stalled motor and
the inverse quasi-static motor on the kernels of :class:`InverseMotor`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.robot.dynamics import DynamicModel, friction_torque, joint_space_matrices
from qpguide.robot.dynparams import MotorParams
from qpguide.robot.motor import (
    InverseMotor,
    current_derivative,
    inverse_current,
    inverse_voltage,
    quasi_static_current,
    wheel_torque,
)

Array = NDArray[np.float64]


def kinetic_energy(model: DynamicModel, xi: ArrayLike) -> float:
    """``1/2 xi' (Mb + J' Iw J) xi`` [J]."""
    v = np.asarray(xi, dtype=float)
    return float(0.5 * v @ model.M_total @ v)


def joint_space_dynamics(t: float, x: ArrayLike, u: ArrayLike, params: DynamicModel) -> Array:
    """State rate in joint space, ``x = (x, y, phi, qdot_1..N[, i_1..N])``: the joint-space
    form of the module docstring, an independent formulation of :func:`body_dynamics`."""
    model = params
    n = model.n_wheels
    xa = np.asarray(x, dtype=float)
    ua = np.asarray(u, dtype=float)
    qd = xa[3:3 + n]
    mp = model.params.motor
    if model.quasi_static:
        i = quasi_static_current(ua, qd, mp)
        tail: list[Array] = []
    else:
        i = xa[3 + n:3 + 2 * n]
        tail = [current_derivative(i, ua, qd, mp)]
    tau = wheel_torque(i, mp)
    xi = model.J_pinv @ qd
    inertia, C = joint_space_matrices(model, float(xi[2]))
    rhs = tau - C @ qd - friction_torque(qd, model)
    if n == 3:
        qdd = np.linalg.solve(inertia, rhs)
    else:
        J = model.J
        qdd = J @ np.linalg.solve(J.T @ inertia @ J, J.T @ rhs)
    c, s = math.cos(xa[2]), math.sin(xa[2])
    posedot = [c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[2]]
    return np.concatenate([posedot, qdd, *tail])


def voltage_for_torque(tau: Array, qdot: Array, motor: MotorParams) -> tuple[Array, Array]:
    """Inverse quasi-static motor (:class:`InverseMotor`): the voltage that makes torque
    ``tau`` at speed ``qdot``.

    Returns
    -------
    u : (N,) array
        Voltage [V], within ``[-Vmax, Vmax]``.
    i : (N,) array
        Current the voltage asks for [A] (before the supply clip).
    """
    inv = InverseMotor(motor)
    i = [0.0] * inv.n
    inverse_current(np.asarray(tau, dtype=float).tolist(), inv.rows, i)
    u = [0.0] * inv.n
    inverse_voltage(i, np.asarray(qdot, dtype=float).tolist(), inv.rows, u)
    return np.array(u), np.array(i)


def motor_dynamics(t: float, x: Array, u: Array, params: MotorParams) -> Array:
    """``di/dt`` in the ``(t, x, u, params)`` convention.

    Parameters
    ----------
    t : float
        Time [s] (the motor is time-invariant).
    x : (N,) array
        Armature currents ``i`` [A].
    u : (2N,) array
        Terminal voltages [V] followed by the wheel speeds [rad/s].
    params : MotorParams
        With every inductance > 0.
    """
    n = params.resistance.size
    u = np.asarray(u, dtype=float)
    return np.asarray(current_derivative(np.asarray(x, dtype=float), u[:n], u[n:], params))


def stall_current(u: Array, motor: MotorParams) -> Array:
    """Steady current of a stalled motor (``qdot = 0``): ``u / R`` within the limits [A]."""
    return np.asarray(quasi_static_current(np.asarray(u, dtype=float),
                                           np.zeros_like(motor.resistance), motor))
