"""``"pid"``: decentralised per-wheel PID velocity servos producing motor voltage.

What the paper's Volksbot ran (docs/method.md section 5): one digital loop per motor,
each knowing only its own wheel. The discrete law, per wheel, every period ``Ts``::

    e_k = r_k - y_k
    I_k = I'_{k-1} + Ki Ts e_k                          (backward-Euler integral)
    D_k = (Tf D_{k-1} - Kd (y_k - y_{k-1})) / (Tf + Ts)  (filtered, on the measurement)
    v_k = Kp e_k + I_k + D_k,     u_k = clip(v_k, -Vmax, Vmax)
    w_k = clip(u_k, ke G y_k - R imax, ke G y_k + R imax)
    I'_k = I_k + (Ts / Tt) (w_k - v_k)                  (back-calculation anti-windup)

The servo sends ``u_k``; the integrator tracks ``w_k``, the voltage the motor effectively
receives under the supply ``Vmax`` and the driver's current limit ``imax`` (which binds
first on the Volksbot: 10 A through 0.611 Ohm is 6.1 V beyond the back-EMF, against 24 V
of supply). The band of ``w_k`` is exact for the quasi-static motor; an inductive one
reaches it within a few ``L / R`` of a change (0.19 ms on the Volksbot, 0.6 ms on the
Robotino and the youBot, against 1 ms periods), so the integrator's correction is then
slightly early, never wrong in sign. The gains come from
:mod:`qpguide.lowlevel.pid_design` (or are given).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError, UnknownOptionError
from qpguide.lowlevel.base import LowLevelController
from qpguide.lowlevel.pid_design import PIDDesign, PIDGains, design_for_model
from qpguide.robot.dynamics import DynamicModel
from qpguide.util.jit import kernel

__all__ = ["PIDServo", "pid_voltage", "PID_COLUMNS"]

Array = NDArray[np.float64]

PID_COLUMNS = ("kp", "ki Ts", "Ts / Tt", "Tf / (Tf + Ts)", "Kd / (Tf + Ts)", "Vmax", "ke G",
               "R imax")
"""Columns of :meth:`PIDServo.constants`, one row per wheel (``Ts / Tt`` is 0 without
anti-windup, and at most 1)."""


@kernel
def pid_voltage(qdot_ref: Any, qdot: Any, yprev: Any, integ: Any, deriv: Any, P: Any,
                has_d: bool, out: Any) -> None:
    """One period of the per-wheel PID servos (module docstring): the voltages ``u_k`` into
    ``out``.

    The one implementation of the law (a kernel: plain Python on lists in
    :meth:`PIDServo.voltage`, compiled into the MuJoCo plant's physics loop).
    ``integ`` (``I'``), ``deriv`` (``D``) and ``yprev`` (the last measurement;
    the measurement itself at the first period) are advanced in place; ``P``
    holds the rows of :meth:`PIDServo.constants`.
    """
    for h in range(len(out)):
        row = P[h]
        y = qdot[h]
        e = qdot_ref[h] - y
        i = integ[h] + row[1] * e
        v = row[0] * e + i
        if has_d:
            d = row[3] * deriv[h] - row[4] * (y - yprev[h])
            deriv[h] = d
            v += d
        yprev[h] = y
        vmax = row[5]
        u = vmax if v > vmax else -vmax if v < -vmax else v
        # The voltage the motor effectively gets: the current limit as a voltage band.
        emf = row[6] * y
        hi = emf + row[7]
        lo = emf - row[7]
        w = hi if u > hi else lo if u < lo else u
        integ[h] = i + row[2] * (w - v)
        out[h] = u


def _as_gains(g: PIDGains | Mapping[str, float]) -> PIDGains:
    """Gains given as :class:`PIDGains` or as a table (study files)."""
    if isinstance(g, PIDGains):
        return g
    try:
        return PIDGains(**g)
    except TypeError:
        raise UnknownOptionError(f"gains: keys must be among kp, ki, kd, tf, tt; got "
                                 f"{sorted(g)}") from None


class PIDServo(LowLevelController):
    """Per-wheel discrete PID velocity servos (module docstring).

    Parameters
    ----------
    model : DynamicModel
    period : float
        ``Ts`` [s].
    bandwidth : float, optional
        Design target [rad/s]; default from the model file.
    phase_margin : float, optional
        Design target [deg]; default from the model file.
    anti_windup : bool
        Back-calculation against the supply and the current limit on
        (default) or off (to show windup).
    gains : PIDGains, dict or sequence of them, optional
        Use these (one for every wheel, or one per wheel) instead of designing.
    """

    name = "pid"

    def __init__(self, model: DynamicModel, period: float, bandwidth: float | None = None,
                 phase_margin: float | None = None, anti_windup: bool = True,
                 gains: PIDGains | Mapping[str, float] | Sequence[PIDGains] | None = None
                 ) -> None:
        super().__init__(model, period)
        n = model.n_wheels
        if gains is None:
            self.designs: list[PIDDesign] | None = design_for_model(model, period, bandwidth,
                                                                    phase_margin)
            g = [d.gains for d in self.designs]
        else:
            self.designs = None
            g = [_as_gains(gains)] * n if isinstance(gains, PIDGains | Mapping) else [
                _as_gains(x) for x in gains]
            if len(g) != n:
                raise OptionError(f"gains: need 1 or {n} PIDGains, got {len(g)}")
        self.gains = g
        Ts = self.period
        self.anti_windup = validate.boolean("anti_windup", anti_windup)
        self.has_derivative = any(x.kd > 0 for x in g)
        mp = model.params.motor
        rimax = mp.resistance * mp.current_limit  # inf: no limit
        self._rows = [[x.kp, x.ki * Ts, min(1.0, Ts / x.tt) if self.anti_windup else 0.0,
                       x.tf / (x.tf + Ts), x.kd / (x.tf + Ts), float(vmax), float(ke), float(ri)]
                      for x, vmax, ke, ri in zip(g, mp.supply_voltage, mp.emf_gain, rimax,
                                                 strict=True)]
        self.reset()

    def reset(self) -> None:
        n = self.n_wheels
        self._int = [0.0] * n
        self._d = [0.0] * n
        self._yprev: list[float] | None = None

    def constants(self) -> Array:
        """``(N, 8)`` array of the :data:`PID_COLUMNS` per wheel (:func:`pid_voltage`)."""
        return np.array(self._rows, dtype=float)

    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        out = [0.0] * self.n_wheels
        yprev = list(qdot) if self._yprev is None else self._yprev
        pid_voltage(qdot_ref, qdot, yprev, self._int, self._d, self._rows, self.has_derivative,
                    out)
        self._yprev = yprev
        return out

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["anti_windup"] = self.anti_windup
        d["gains"] = [asdict(g) for g in self.gains]
        if self.designs is not None:
            a = self.designs[0]
            d.update(bandwidth=a.bandwidth, phase_margin=a.phase_margin,
                     achieved=asdict(a.achieved))
        return d
