"""``"pid"``: decentralised per-wheel PID velocity servos producing motor voltage.

What the paper's Volksbot ran (docs/method.md section 5): one digital loop per motor,
each knowing only its own wheel. The discrete law, per wheel, every period
``Ts``::

    e_k = r_k - y_k
    I_k = I'_{k-1} + Ki Ts e_k                          (backward-Euler integral)
    D_k = (Tf D_{k-1} - Kd (y_k - y_{k-1})) / (Tf + Ts)  (filtered, on the measurement)
    v_k = Kp e_k + I_k + D_k,     u_k = clip(v_k, -Vmax, Vmax)
    w_k = clip(u_k, ke G y_k - R imax, ke G y_k + R imax)
    I'_k = I_k + (Ts / Tt) (w_k - v_k)                  (back-calculation anti-windup)

The servo sends ``u_k``; the integrator tracks ``w_k``, the voltage the motor
effectively receives. Two saturations act: the supply ``Vmax`` and the
driver's current limit ``imax``, which binds first on the Volksbot (10 A
through 0.611 Ohm is 6.1 V of drive beyond the back-EMF, against 24 V of
supply). A clipped current ``i = clip((u - ke G qdot) / R, -imax, imax)`` is
the current of the effective voltage ``w = clip(u, ke G qdot - R imax, ke G
qdot + R imax)`` (exact for the quasi-static motor). For an inductive motor
the driver holds ``i = +-imax`` with ``di/dt = 0`` once the limit is reached,
so the same band is the effective voltage there; it is reached within a few
``L / R`` of a change (0.19 ms on the Volksbot, 0.6 ms on the Robotino and the
youBot, against 1 ms periods), so for those a part of the period sees less
than the band, and the integrator's correction is slightly early, never wrong
in sign.

The gains come from :mod:`qpguide.lowlevel.pid_design` (or are given).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

from qpguide import validate
from qpguide.errors import OptionError, UnknownOptionError
from qpguide.lowlevel.base import LowLevelController
from qpguide.lowlevel.pid_design import PIDDesign, PIDGains, design_for_model
from qpguide.robot.dynamics import DynamicModel

__all__ = ["PIDServo"]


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
        self._kp = [x.kp for x in g]
        self._kiTs = [x.ki * Ts for x in g]
        self._aw = [min(1.0, Ts / x.tt) if self.anti_windup else 0.0 for x in g]
        self._dA = [x.tf / (x.tf + Ts) for x in g]
        self._dB = [x.kd / (x.tf + Ts) for x in g]
        self._has_d = any(x.kd > 0 for x in g)
        mp = model.params.motor
        self._ke = [float(v) for v in mp.emf_gain]
        self._rimax = [float(v) for v in mp.resistance * mp.current_limit]  # inf: no limit
        self.reset()

    def reset(self) -> None:
        n = self.n_wheels
        self._int = [0.0] * n
        self._d = [0.0] * n
        self._yprev: list[float] | None = None

    def voltage(self, qdot_ref: list[float], qddot_ref: list[float],
                qdot: list[float]) -> list[float]:
        out = []
        yprev = self._yprev if self._yprev is not None else qdot
        for h in range(self.n_wheels):
            y = qdot[h]
            e = qdot_ref[h] - y
            integ = self._int[h] + self._kiTs[h] * e
            v = self._kp[h] * e + integ
            if self._has_d:
                d = self._dA[h] * self._d[h] - self._dB[h] * (y - yprev[h])
                self._d[h] = d
                v += d
            vmax = self._vmax[h]
            u = vmax if v > vmax else -vmax if v < -vmax else v
            # The voltage the motor effectively gets: the current limit as a voltage band.
            emf = self._ke[h] * y
            hi = emf + self._rimax[h]
            lo = emf - self._rimax[h]
            w = hi if u > hi else lo if u < lo else u
            self._int[h] = integ + self._aw[h] * (w - v)
            out.append(u)
        self._yprev = list(qdot)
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
