"""``"computed_torque"``: model-based wheel torques, mapped to voltage by the inverse motor.

``docs/method.md`` section 6: with the joint-space model ``I qddot + (C(w) + F) qdot +
tau_c = tau`` (range-space version for N > 3, :mod:`qpguide.robot.dynamics`)::

    tau = (C(w) + F) qdot + tau_c(qdot) + I (qddot_ref + Kd (qdot_ref - qdot))

gives ``qddot = qddot_ref + Kd (qdot_ref - qdot)`` when the model is exact: each
wheel-speed error decays as ``exp(-Kd t)``, whatever the coupling. The yaw rate
``w`` is the one the measured wheel speeds imply (``J+ qdot``). The torque is
turned into a current ``tau / (eta G kt)`` (clipped to the driver limit) and a
voltage ``R i + ke G qdot`` (clipped to the supply), the quasi-static inverse
of :mod:`qpguide.robot.motor` (:class:`~qpguide.robot.motor.InverseMotor`).

Model mismatch: the controller may be given mass, inertia and friction scaled
by factors (:meth:`~qpguide.robot.dynparams.DynamicsParams.scaled`) while the
plant keeps the true values.
"""

from __future__ import annotations

import math
from typing import Any

from qpguide import validate
from qpguide.lowlevel.base import LowLevelController
from qpguide.robot.dynamics import DynamicModel, dynamic_model, joint_space_matrices
from qpguide.robot.motor import InverseMotor

__all__ = ["ComputedTorque"]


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
        if self.factors == (1.0, 1.0, 1.0):
            inner = model
        else:
            inner = dynamic_model(model.robot, model.params.scaled(*self.factors),
                                  motor_model=model.motor_model)
        self.inner = inner
        inertia, C1 = joint_space_matrices(inner, 1.0)  # C(w) = w C(1)
        self._I = [[float(v) for v in row] for row in inertia]
        self._C1 = [[float(v) for v in row] for row in C1]
        self._jw = [float(v) for v in inner.J_pinv[2]]
        p = inner.params
        self._fv = [float(v) for v in p.wheel.viscous_friction]
        self._fc = [float(v) for v in p.wheel.coulomb_friction]
        self._wc = float(p.coulomb_speed)
        self._motor = InverseMotor(p.motor)

    def reset(self) -> None:
        """Computed torque has no state."""

    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        n = self.n_wheels
        kd = self.kd
        w = 0.0
        for h in range(n):
            w += self._jw[h] * qdot[h]
        y = [qddot_ref[h] + kd * (qdot_ref[h] - qdot[h]) for h in range(n)]
        torque = []
        tanh = math.tanh
        for h in range(n):
            Ih, Ch = self._I[h], self._C1[h]
            tau = self._fv[h] * qdot[h] + self._fc[h] * tanh(qdot[h] / self._wc)
            for k in range(n):
                tau += w * Ch[k] * qdot[k] + Ih[k] * y[k]
            torque.append(tau)
        return self._motor.voltage(self._motor.current(torque), qdot)

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(kd=self.kd, mass_factor=self.factors[0], inertia_factor=self.factors[1],
                 friction_factor=self.factors[2])
        return d
