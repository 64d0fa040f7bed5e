"""The brushed DC motor behind each wheel, ``docs/method.md`` section 6.

Per wheel, with gear ratio ``G`` (motor speed ``G qdot``)::

    L di/dt = u - R i - ke G qdot          tau = eta G kt i
    |u| <= Vmax (supply)                   |i| <= imax (driver current limit)

``L = 0`` gives the quasi-static motor ``i = (u - ke G qdot) / R``. The driver limits the
current cycle by cycle, far faster than any loop here, so the limit is a clip of ``i`` (of
the quasi-static current, or of the inductive state after every integration step).

Limitation (gear efficiency): ``eta`` applies in all four quadrants, as docs/method.md
writes it. When the wheel back-drives the motor (``tau qdot < 0``: braking, reversing) a
real gear's torque per ampere at the wheel is ``G kt / eta``: the model understates it by
``eta^2`` (0.72 for the Volksbot's 0.85), so decelerations at the current limit take longer
than on a real gear, and a back-driven wheel's energy balance is wrong. The driving
quadrants are exact within the model.

The functions take the backend ``ops`` (:mod:`qpguide.robot.backends`); with
``applied=True`` the voltage is taken as already clipped to the supply by
:func:`applied_voltage` (the integrator clips a held voltage once per period).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.robot.backends import NUMPY, Ops
from qpguide.robot.dynparams import MotorParams
from qpguide.util.jit import kernel

__all__ = ["applied_voltage", "quasi_static_current", "current_derivative", "limit_current",
           "wheel_torque", "InverseMotor", "inverse_current",
           "inverse_voltage", "INVERSE_COLUMNS", "MotorDrive", "drive_torque", "drive_applied",
           "MOTOR_COLUMNS"]

Array = NDArray[np.float64]


def applied_voltage(u: Any, motor: MotorParams, ops: Ops = NUMPY) -> Any:
    """The terminal voltage the supply can give: ``u`` clipped to ``[-Vmax, Vmax]`` [V]."""
    V = ops.const(motor.supply_voltage)
    return ops.clip(u, -V, V)


def limit_current(i: Any, motor: MotorParams, ops: Ops = NUMPY) -> Any:
    """``i`` clipped to the driver limit ``[-imax, imax]`` [A]."""
    imax = ops.const(motor.current_limit)
    return ops.clip(i, -imax, imax)


def quasi_static_current(u: Any, qdot: Any, motor: MotorParams, ops: Ops = NUMPY, *,
                         applied: bool = False) -> Any:
    """Armature current of the quasi-static motor (``L = 0``) [A].

    Parameters
    ----------
    u : (N,) array
        Commanded terminal voltage [V] (clipped to the supply unless ``applied``).
    qdot : (N,) array
        Wheel speed [rad/s].
    motor : MotorParams
    ops : backend
    applied : bool
        ``u`` is already within the supply.
    """
    v = u if applied else applied_voltage(u, motor, ops)
    e = ops.const(motor.emf_gain) * qdot
    return limit_current((v - e) / ops.const(motor.resistance), motor, ops)


def current_derivative(i: Any, u: Any, qdot: Any, motor: MotorParams, ops: Ops = NUMPY, *,
                       applied: bool = False) -> Any:
    """``di/dt = (u - R i - ke G qdot) / L`` of the inductive motor [A/s] (``u`` clipped to
    the supply unless ``applied``)."""
    v = u if applied else applied_voltage(u, motor, ops)
    e = ops.const(motor.emf_gain) * qdot
    R = ops.const(motor.resistance)
    return (v - R * i - e) / ops.const(motor.inductance)


def wheel_torque(i: Any, motor: MotorParams, ops: Ops = NUMPY) -> Any:
    """``tau = eta G kt i``: torque at the wheel axle [N m] (``eta`` in every quadrant, a
    limitation: module docstring)."""
    return ops.const(motor.torque_gain) * i


def _rows(*columns: Array) -> list[list[float]]:
    """One row of plain floats per wheel: numpy costs tens of microseconds per call on
    three-element arrays, and the kernels run in a plant's or a loop's inner loop."""
    return [[float(v) for v in row] for row in zip(*columns, strict=True)]


INVERSE_COLUMNS = ("kt", "imax", "R", "ke", "Vmax")
"""Columns of :attr:`InverseMotor.rows`, one row per wheel."""


@kernel
def inverse_current(tau: Any, M: Any, out: Any) -> None:
    """``tau / (eta G kt)`` within the current limit [A], into ``out`` (``M``: the rows of
    :class:`InverseMotor`)."""
    for h in range(len(out)):
        i = tau[h] / M[h][0]
        imax = M[h][1]
        out[h] = imax if i > imax else -imax if i < -imax else i


@kernel
def inverse_voltage(current: Any, qdot: Any, M: Any, out: Any) -> None:
    """``R i + ke G qdot`` within the supply [V], into ``out`` (may be ``current`` itself;
    NaN stays NaN).

    The supply clip is written into this loop: a computed-torque loop calls
    this every period, and a second pass costs it twice the time.
    """
    for h in range(len(out)):
        row = M[h]
        u = row[2] * current[h] + row[3] * qdot[h]
        vm = row[4]
        out[h] = vm if u > vm else -vm if u < -vm else u


class InverseMotor:
    """Inverse quasi-static motor of every wheel: ``i = tau / (eta G kt)`` clipped to the
    current limit, then ``u = R i + ke G qdot`` clipped to the supply.

    With ``L > 0`` the current lags by ``L / R`` (0.2 ms for the Volksbot's motors), which a
    1 kHz loop does not see. :func:`inverse_current` and :func:`inverse_voltage` run on
    :attr:`rows` (the :data:`INVERSE_COLUMNS` per wheel as plain floats), behind the
    computed-torque loop.
    """

    def __init__(self, motor: MotorParams) -> None:
        self.n = int(motor.resistance.size)
        self.rows = _rows(motor.torque_gain, motor.current_limit, motor.resistance,
                          motor.emf_gain, motor.supply_voltage)

    def constants(self) -> Array:
        """``(N, 5)`` array of :attr:`rows`."""
        return np.array(self.rows, dtype=float)


MOTOR_COLUMNS = ("ke", "R", "imax", "kt", "decay", "mean", "Vmax")
"""Columns of :meth:`MotorDrive.constants`, one row per wheel."""


@kernel
def drive_applied(u: Any, C: Any, out: Any) -> None:
    """The voltages ``u`` within the supply [V] into ``out`` (NaN stays NaN;
    ``C``: the rows of :meth:`MotorDrive.constants`)."""
    for h in range(len(out)):
        vm = C[h][6]
        v = u[h]
        out[h] = vm if v > vm else -vm if v < -vm else v


@kernel
def drive_torque(u: Any, qdot: Any, current: Any, C: Any, quasi_static: bool, out: Any) -> None:
    """Wheel torques [N m] over one step of held voltages ``u`` [V] (:class:`MotorDrive`).

    The one implementation of the stepped motor (plain Python on lists, compiled into the
    MuJoCo plant's physics loop). ``u`` must be within the supply; ``current`` [A] is
    advanced in place; ``C`` holds the rows of :meth:`MotorDrive.constants`; the torques
    are written to ``out``.
    """
    for h in range(len(out)):
        row = C[h]
        iss = (u[h] - row[0] * qdot[h]) / row[1]
        imax = row[2]
        if quasi_static:
            i = imax if iss > imax else -imax if iss < -imax else iss
            current[h] = i
            out[h] = row[3] * i
            continue
        i0 = current[h]
        i1 = iss + (i0 - iss) * row[4]
        mean = iss + (i0 - iss) * row[5]
        current[h] = imax if i1 > imax else -imax if i1 < -imax else i1
        mean = imax if mean > imax else -imax if mean < -imax else mean
        out[h] = row[3] * mean


class MotorDrive:
    """The motors of every wheel under held voltages, stepped exactly (:func:`drive_torque`).

    For a plant that advances in steps ``h`` with the wheel speed known at the start of
    each step (the contact-physics plant). The inductive motor is integrated exactly over
    the step with ``u`` and ``qdot`` held: ``i(h) = i_ss + (i_0 - i_ss) exp(-h R / L)``,
    ``i_ss = (u - ke G qdot) / R`` (stable for any ``h``, also ``h >> L / R``); the torque
    of the step uses the mean current over it. The current is clipped to the driver limit.

    Parameters
    ----------
    motor : MotorParams
    quasi_static : bool
        Use ``L = 0`` even if the motors have an inductance.
    step : float
        ``h`` [s].
    """

    def __init__(self, motor: MotorParams, quasi_static: bool, step: float) -> None:
        self.n = int(motor.resistance.size)
        self.quasi_static = quasi_static or motor.quasi_static
        decay = mean = np.ones(self.n)
        if not self.quasi_static:
            tau = motor.electrical_time_constant
            decay = np.array([math.exp(-step / float(t)) for t in tau])
            mean = np.array([float(t) / step * (1.0 - float(d))
                             for t, d in zip(tau, decay, strict=True)])
        self._rows = _rows(motor.emf_gain, motor.resistance, motor.current_limit,
                           motor.torque_gain, decay, mean, motor.supply_voltage)
        self.current = [0.0] * self.n

    def constants(self) -> Array:
        """``(N, 7)`` array of the :data:`MOTOR_COLUMNS` per wheel (``decay = mean = 1`` for
        the quasi-static motor, which does not read them)."""
        return np.array(self._rows, dtype=float)

    def reset(self) -> None:
        """Zero currents (the robot starts at rest)."""
        self.current = [0.0] * self.n

    def torque(self, u: list[float], qdot: list[float]) -> list[float]:
        """Wheel torques [N m] over the next step under voltages ``u`` [V] within the supply."""
        out = [0.0] * self.n
        drive_torque(u, qdot, self.current, self._rows, self.quasi_static, out)
        return out
