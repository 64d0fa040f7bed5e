"""``"computed_torque"``: model-based wheel torques, mapped to voltage by the inverse motor.

``docs/method.md`` section 6: with the joint-space model ``I qddot + (C(w) + F) qdot +
tau_c = tau`` (range-space version for N > 3, :mod:`qpguide.robot.dynamics`)::

    tau = (C(w) + F) qdot + tau_c(qdot) + I (qddot_ref + Kd (qdot_ref - qdot))

gives ``qddot = qddot_ref + Kd (qdot_ref - qdot)`` when the model is exact: each
wheel-speed error decays as ``exp(-Kd t)``, whatever the coupling. The yaw rate ``w`` is
the one the measured wheel speeds imply (``J+ qdot``); the torque becomes a voltage by
:class:`~qpguide.robot.motor.InverseMotor`. For model mismatch studies the controller's
model may have mass, inertia and friction scaled
(:meth:`~qpguide.robot.dynparams.DynamicsParams.scaled`) while the plant keeps the true ones.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.lowlevel.base import LowLevelController
from qpguide.robot.dynamics import DynamicModel, dynamic_model, joint_space_matrices
from qpguide.robot.motor import InverseMotor, inverse_current, inverse_voltage
from qpguide.util.jit import kernel

__all__ = ["ComputedTorque", "computed_torque_voltage", "CT_COLUMNS"]

Array = NDArray[np.float64]

CT_COLUMNS = ("(J+)_3h", "viscous friction", "Coulomb friction")
"""Per-wheel columns of the computed-torque constants: the yaw-rate row of ``J+`` and
the wheel's friction."""


@kernel
def computed_torque_voltage(qdot_ref: Any, qddot_ref: Any, qdot: Any, I: Any, C1: Any,
                            rows: Any, M: Any, wc: float, kd: float, y: Any, out: Any) -> None:
    """One period of the computed-torque law (module docstring): the voltages into ``out``.

    The one implementation of the law (plain Python on lists in :meth:`ComputedTorque.voltage`,
    compiled into the MuJoCo plant's physics loop). ``I`` and ``C1`` are the joint-space
    inertia and ``C(1)``, ``rows`` the :data:`CT_COLUMNS`, ``M`` the inverse motor's rows,
    ``wc`` the Coulomb speed; ``y`` is scratch of N floats.
    """
    n = len(out)
    w = 0.0
    for h in range(n):
        w += rows[h][0] * qdot[h]
    for h in range(n):
        y[h] = qddot_ref[h] + kd * (qdot_ref[h] - qdot[h])
    for h in range(n):
        Ih, Ch = I[h], C1[h]
        tau = rows[h][1] * qdot[h] + rows[h][2] * math.tanh(qdot[h] / wc)
        for k in range(n):
            tau += w * Ch[k] * qdot[k] + Ih[k] * y[k]
        out[h] = tau
    inverse_current(out, M, out)
    inverse_voltage(out, qdot, M, out)


class ComputedTorque(LowLevelController):
    """Computed-torque wheel-speed servo (module docstring).

    Parameters
    ----------
    model : DynamicModel
        The true plant; the controller's own model is built from it and the factors.
    period : float
        ``Ts`` [s].
    kd : float, optional
        ``Kd`` [1/s]; default from the model file's ``[dynamics.lowlevel]``.
    mass_factor, inertia_factor, friction_factor : float
        The controller's model has ``m``, the inertias (``Jz``, wheel spin,
        rotor) and the friction multiplied by these (1: exact model).
    """

    name = "computed_torque"

    def __init__(self, model: DynamicModel, period: float, kd: float | None = None,
                 mass_factor: float = 1.0, inertia_factor: float = 1.0,
                 friction_factor: float = 1.0) -> None:
        super().__init__(model, period)
        kd = model.params.lowlevel.computed_torque_kd if kd is None else kd
        self.kd = validate.positive("kd", kd, "1/s")
        self.factors = (validate.positive("mass_factor", mass_factor),
                        validate.positive("inertia_factor", inertia_factor),
                        validate.positive("friction_factor", friction_factor))
        inner = model if self.factors == (1.0, 1.0, 1.0) else dynamic_model(
            model.robot, model.params.scaled(*self.factors), motor_model=model.motor_model)
        inertia, C1 = joint_space_matrices(inner, 1.0)  # C(w) = w C(1)
        self._I = [[float(v) for v in row] for row in inertia]
        self._C1 = [[float(v) for v in row] for row in C1]
        p = inner.params
        self._rows = [[float(a), float(b), float(c)] for a, b, c in zip(
            inner.J_pinv[2], p.wheel.viscous_friction, p.wheel.coulomb_friction, strict=True)]
        self._wc = float(p.coulomb_speed)
        self._motor = InverseMotor(p.motor)

    def reset(self) -> None:
        """Computed torque has no state."""

    def constants(self) -> tuple[Array, Array, Array, Array, float]:
        """``(I, C(1), rows, inverse motor, coulomb speed)`` as arrays, the arguments of
        :func:`computed_torque_voltage` (``rows``: :data:`CT_COLUMNS` per wheel)."""
        return (np.array(self._I), np.array(self._C1), np.array(self._rows),
                self._motor.constants(), self._wc)

    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        n = self.n_wheels
        out = [0.0] * n
        computed_torque_voltage(qdot_ref, qddot_ref, qdot, self._I, self._C1, self._rows,
                                self._motor.rows, self._wc, self.kd, [0.0] * n, out)
        return out

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(kd=self.kd, mass_factor=self.factors[0], inertia_factor=self.factors[1],
                 friction_factor=self.factors[2])
        return d
