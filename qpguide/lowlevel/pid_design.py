"""Gain design of the ``"pid"`` wheel servos with python-control, verified on our own grid.

:func:`design_pid` places a PI (``Kd = 0``: the plant is first order but for the fast
electrical pole, and a D term would only amplify encoder noise) on the wheel's plant,
voltage to wheel speed (:func:`wheel_plant`) under a zero-order hold, with its crossover
where the phase margin is exact and the closed-loop -3 dB bandwidth meets the target; the
figures are then verified by :mod:`qpguide.lowlevel.loop`.

Below the motor's pole (a slow servo): the motor with its back-EMF is a first-order lag
``K / (tau s + 1)`` (7.8 rad/s on the Volksbot wheel), and the margin of any PI crossing
over at ``wc << 1 / tau`` is near 90 deg or more, so a lower target is out of reach. There
the PI's zero cancels the motor pole (``Ti = Kp / Ki = tau``, lambda tuning): the loop is
an integrator ``Kp K / (tau s)`` up to the electrical pole and the hold, and ``Kp`` is placed
by root finding on the verified bandwidth; the margin is what that loop has, at least the
target (:attr:`PIDDesign.method` ``"pole_cancellation"``, else ``"phase_margin"``).

Known trap (:func:`modal_figures`): the design plant uses the diagonal ``I_hh`` of the
joint-space inertia, but the chassis couples the wheels. With identical wheels the
decentralised loops decouple along the eigenvectors of ``I`` (translation and rotation),
whose inertias differ from ``I_hh`` by factors up to three with the Volksbot's 1:8 gear, so
the coupled modes miss the design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import brentq

from qpguide import validate
from qpguide.errors import OptionError
from qpguide.lowlevel.loop import (
    LoopFigures,
    analyse_loop,
    closed_loop_bandwidth,
    frequency_response,
)
from qpguide.robot.dynamics import DynamicModel, joint_space_matrices

__all__ = ["PIDGains", "PIDDesign", "ModalLoop", "wheel_plant", "design_pid",
           "design_for_model", "controller_tf", "modal_figures", "design_miss",
           "BANDWIDTH_TOLERANCE"]

BANDWIDTH_TOLERANCE = 1e-3
"""Relative deviation of the verified bandwidth from its target that a design accepts."""


@dataclass(frozen=True)
class PIDGains:
    """Gains of one wheel's servo.

    Attributes
    ----------
    kp : float
        [V s/rad].
    ki : float
        [V/rad].
    kd : float
        [V s^2/rad] (0 for the designed PI).
    tf : float
        Derivative filter time constant [s].
    tt : float
        Anti-windup tracking time constant [s] (``Ti = Kp / Ki`` for a PI; Astrom and
        Hagglund recommend ``Td < Tt < Ti``).
    """

    kp: float
    ki: float
    kd: float = 0.0
    tf: float = 0.0
    tt: float = math.inf

    def __post_init__(self) -> None:
        for k in ("kp", "ki", "kd", "tf"):
            validate.nonnegative(f"PID gain {k}", getattr(self, k))
        if not (isinstance(self.tt, int | float) and self.tt > 0):
            raise OptionError(f"PID gain tt: must be > 0 [s], got {self.tt!r}")


@dataclass(frozen=True)
class PIDDesign:
    """A designed wheel servo and what it achieves on its design plant.

    Attributes
    ----------
    gains : PIDGains
    bandwidth, phase_margin : float
        Targets [rad/s], [deg].
    period : float
        ``Ts`` [s].
    inertia : float
        Wheel inertia of the design plant, ``I_hh`` [kg m^2].
    achieved : LoopFigures
        Verified on the design plant.
    method : {"phase_margin", "pole_cancellation"}
        How the PI was placed (module docstring).
    """

    gains: PIDGains
    bandwidth: float
    phase_margin: float
    period: float
    inertia: float
    achieved: LoopFigures
    method: str = "phase_margin"


def wheel_plant(torque_gain: float, emf_gain: float, resistance: float, inductance: float,
                inertia: float, viscous: float) -> Any:
    """Voltage to wheel speed of one wheel with inertia ``inertia`` (continuous TF).

    ``P(s) = eta G kt / ((L s + R)(I s + f) + eta G kt ke G)``; Coulomb friction
    is left out (it is a constant disturbance the integral rejects).
    """
    import control

    den = np.polyadd(np.polymul([inductance, resistance], [inertia, viscous]),
                     [torque_gain * emf_gain])
    den = np.trim_zeros(den, "f")
    return control.tf([torque_gain], den)


def controller_tf(gains: PIDGains, period: float) -> Any:
    """``C(z) = Kp + Ki Ts z / (z - 1) + Kd (z - 1) / ((Tf + Ts) z - Tf)`` (loop gain view)."""
    import control

    Ts = period
    C = control.tf([gains.kp], [1.0], Ts) + control.tf([gains.ki * Ts, 0.0], [1.0, -1.0], Ts)
    if gains.kd > 0:
        C = C + control.tf([gains.kd, -gains.kd], [gains.tf + Ts, -gains.tf], Ts)
    return control.minreal(C, verbose=False)


def _pi_at(Pd: Any, wc: float, pm_deg: float, Ts: float) -> tuple[float, float]:
    """PI gains putting ``L(e^{j wc Ts}) = -e^{j pm}`` (crossover at ``wc``, margin ``pm``)."""
    P = complex(frequency_response(Pd, wc))
    target = -np.exp(1j * math.radians(pm_deg)) / P
    a = Ts / (1.0 - np.exp(-1j * wc * Ts))  # backward-Euler integrator at wc
    ki = float(target.imag / a.imag)
    kp = float(target.real - ki * a.real)
    return kp, ki


def _closed_bandwidth(Pd: Any, kp: float, ki: float, Ts: float) -> float:
    """-3 dB frequency of ``C P / (1 + C P)`` for a PI (unit DC gain), refined [rad/s]."""

    def loop(w: Any) -> Any:
        z = np.exp(1j * np.asarray(w) * Ts)
        return frequency_response(Pd, w) * (kp + ki * Ts * z / (z - 1.0))

    grid = np.geomspace(1e-3, math.pi / Ts * (1 - 1e-9), 3000)
    bw = closed_loop_bandwidth(loop, grid, 1.0)
    return math.inf if bw is None else bw


@lru_cache(maxsize=256)
def _design_cached(torque_gain: float, emf_gain: float, resistance: float, inductance: float,
                   inertia: float, viscous: float, period: float, bandwidth: float,
                   phase_margin: float) -> PIDDesign:
    import control

    P = wheel_plant(torque_gain, emf_gain, resistance, inductance, inertia, viscous)
    Ts = period
    Pd = control.sample_system(P, Ts, method="zoh")
    w_nyq = math.pi / Ts

    def err(wc: float) -> float:
        kp, ki = _pi_at(Pd, wc, phase_margin, Ts)
        if kp <= 0 or ki <= 0:
            return math.nan
        return _closed_bandwidth(Pd, kp, ki, Ts) - bandwidth

    grid = np.geomspace(bandwidth / 20.0, min(bandwidth * 5.0, 0.5 * w_nyq), 60)
    errs = [err(float(x)) for x in grid]
    bracket = next(((float(grid[k]), float(grid[k + 1])) for k in range(grid.size - 1)
                    if math.isfinite(errs[k]) and math.isfinite(errs[k + 1])
                    and errs[k] * errs[k + 1] <= 0), None)
    if bracket is None:
        tau = _motor_time_constant(P)
        if bandwidth * tau < 1.0:
            return _pole_cancellation(P, Pd, tau, Ts, bandwidth, phase_margin, inertia)
        raise OptionError(
            f"design_pid: no PI reaches bandwidth {bandwidth} rad/s with phase margin "
            f"{phase_margin} deg at Ts = {Ts} s on this wheel (plant poles at "
            f"{', '.join(f'{-float(np.real(p)):.3g}' for p in control.poles(P))} rad/s); "
            "lower the bandwidth or the phase margin, or raise the low-level rate")
    lo, hi = bracket
    wc = brentq(err, lo, hi, xtol=1e-6 * bandwidth)
    kp, ki = _pi_at(Pd, wc, phase_margin, Ts)
    gains = PIDGains(kp=kp, ki=ki, tt=kp / ki)
    achieved = analyse_loop(controller_tf(gains, Ts) * Pd)
    if (not achieved.stable or abs(achieved.phase_margin - phase_margin) > 0.1
            or not abs(achieved.bandwidth / bandwidth - 1.0) <= BANDWIDTH_TOLERANCE):
        raise OptionError(
            f"design_pid: verification failed ({achieved.describe()}) for targets "
            f"{bandwidth} rad/s, {phase_margin} deg; lower the bandwidth")
    return PIDDesign(gains=gains, bandwidth=bandwidth, phase_margin=phase_margin, period=Ts,
                     inertia=inertia, achieved=achieved)


def _motor_time_constant(P: Any) -> float:
    """``tau`` [s] of the slowest pole of the wheel plant (the mechanical one, with back-EMF).

    Raises
    ------
    OptionError
        The slowest pole is at 0 (no back-EMF and no viscous friction: nothing for a PI
        zero to cancel) or complex.
    """
    import control

    poles = np.asarray(control.poles(P))
    slow = poles[np.argmin(np.abs(np.real(poles)))]
    if abs(np.real(slow)) == 0.0 or abs(np.imag(slow)) > 1e-9 * abs(slow):
        raise OptionError(f"design_pid: the wheel plant's slowest pole is {complex(slow):.4g}, "
                          "not a real stable pole a PI zero can cancel; give the motor a "
                          "back-EMF constant or the wheel viscous friction in [dynamics], or "
                          "ask for a bandwidth above the motor's pole")
    return 1.0 / float(abs(np.real(slow)))


def _pole_cancellation(P: Any, Pd: Any, tau: float, Ts: float, bandwidth: float,
                       phase_margin: float, inertia: float) -> PIDDesign:
    """The PI whose zero cancels the motor pole, at the target bandwidth (module docstring)."""
    Ti = tau
    dc = float(np.real(frequency_response(Pd, 1e-9)))

    def err(kp: float) -> float:
        return _closed_bandwidth(Pd, kp, kp / Ti, Ts) - bandwidth

    kp0 = bandwidth * Ti / dc  # the integrator Kp K / (Ti s) crosses over at the target
    lo, hi = kp0 / 4.0, kp0 * 4.0
    if not (err(lo) < 0.0 < err(hi)):
        raise OptionError(
            f"design_pid: no PI with its zero on the motor pole ({1 / tau:.3g} rad/s) reaches "
            f"bandwidth {bandwidth} rad/s at Ts = {Ts} s on this wheel; raise the low-level "
            "rate or change the bandwidth")
    kp = brentq(err, lo, hi, xtol=1e-9 * kp0)
    gains = PIDGains(kp=kp, ki=kp / Ti, tt=Ti)
    achieved = analyse_loop(controller_tf(gains, Ts) * Pd, w_min=bandwidth / 100.0)
    if (not achieved.stable or achieved.phase_margin < phase_margin - 0.1
            or not abs(achieved.bandwidth / bandwidth - 1.0) <= BANDWIDTH_TOLERANCE):
        raise OptionError(
            f"design_pid: verification failed ({achieved.describe()}) for the pole-cancelling "
            f"PI at {bandwidth} rad/s with at least {phase_margin} deg; change the bandwidth")
    return PIDDesign(gains=gains, bandwidth=bandwidth, phase_margin=phase_margin, period=Ts,
                     inertia=inertia, achieved=achieved, method="pole_cancellation")


def design_pid(plant: tuple[float, float, float, float, float, float], period: float,
               bandwidth: float, phase_margin: float) -> PIDDesign:
    """Design a PI wheel servo for a closed-loop bandwidth and a phase margin.

    Parameters
    ----------
    plant : (eta G kt, ke G, R, L, I, f)
        Torque gain [N m/A], back-EMF gain [V s/rad], resistance [Ohm],
        inductance [H], wheel inertia [kg m^2], viscous friction [N m s/rad]
        (:func:`wheel_plant`).
    period : float
        ``Ts`` [s].
    bandwidth : float
        Closed-loop -3 dB bandwidth [rad/s].
    phase_margin : float
        [deg], in (0, 180). A PI of positive gains adds between -90 and 0 deg of phase, so
        less than ``180 deg`` plus the plant's phase at the crossover is reachable (about
        99.5 deg for the Volksbot wheel at 30 rad/s); the design says so when a target is
        out of reach.

    Returns
    -------
    PIDDesign
        Its ``achieved`` figures are verified: stable, bandwidth within
        :data:`BANDWIDTH_TOLERANCE` of the target, phase margin within 0.1 deg of the
        target (``method="phase_margin"``) or at least the target
        (``method="pole_cancellation"``).

    Raises
    ------
    OptionError
        If no PI meets the targets at this sample rate, or a target is out of range.
    """
    validate.positive("bandwidth", bandwidth, "rad/s")
    validate.number("phase_margin", phase_margin, unit="deg", lo=0.0, hi=180.0, lo_open=True,
                    hi_open=True)
    return _design_cached(*(float(v) for v in plant), float(period), float(bandwidth),
                          float(phase_margin))


def _wheel_params(model: DynamicModel, h: int, inertia: float
                  ) -> tuple[float, float, float, float, float, float]:
    mp = model.params.motor
    return (float(mp.torque_gain[h]), float(mp.emf_gain[h]), float(mp.resistance[h]),
            float(mp.inductance[h]) if not model.quasi_static else 0.0, inertia,
            float(model.params.wheel.viscous_friction[h]))


def design_for_model(model: DynamicModel, period: float, bandwidth: float | None = None,
                     phase_margin: float | None = None) -> list[PIDDesign]:
    """One design per wheel, on the diagonal ``I_hh`` of the joint-space inertia.

    Defaults from the model file's ``[dynamics.lowlevel]``.
    """
    ll = model.params.lowlevel
    bw = ll.pid_bandwidth if bandwidth is None else bandwidth
    pm = ll.pid_phase_margin if phase_margin is None else phase_margin
    inertia, _ = joint_space_matrices(model, 0.0)
    return [design_pid(_wheel_params(model, h, float(inertia[h, h])), period, bw, pm)
            for h in range(model.n_wheels)]


@dataclass(frozen=True)
class ModalLoop:
    """One coupled mode of the decentralised loops.

    Attributes
    ----------
    label : str
        ``"translation"``, ``"rotation"`` or ``"mixed"``.
    inertia : float
        Modal inertia seen by every wheel's servo [kg m^2].
    achieved : LoopFigures
    """

    label: str
    inertia: float
    achieved: LoopFigures


def modal_figures(model: DynamicModel, design: PIDDesign) -> list[ModalLoop] | None:
    """What the decentralised servos achieve on the coupled modes at rest.

    With identical wheels, motors and gains the loops decouple along the
    generalised eigenvectors of ``(J' I J, J' J)`` (the eigenvectors of ``I``
    for N = 3); each mode is the design loop with the modal inertia in place
    of ``I_hh``. Returns ``None`` when the wheels differ (no such decoupling).
    """
    import control

    p = model.params
    per_wheel = [p.motor.torque_gain, p.motor.emf_gain, p.motor.resistance,
                 p.motor.inductance, p.wheel.viscous_friction, p.wheel_inertia]
    if any(float(np.ptp(a)) > 1e-12 * max(1.0, float(np.abs(a).max())) for a in per_wheel):
        return None
    inertia, _ = joint_space_matrices(model, 0.0)
    J = model.J
    lam, V = eigh(J.T @ inertia @ J, J.T @ J)
    out = []
    for k in range(lam.size):
        q = J @ V[:, k]
        ql = J[:, :2] @ V[:2, k]
        share = float(ql @ ql / (q @ q))
        label = ("translation" if share > 0.99 else "rotation" if share < 0.01 else "mixed")
        P = wheel_plant(*_wheel_params(model, 0, float(lam[k])))
        Pd = control.sample_system(P, design.period, method="zoh")
        fig = analyse_loop(controller_tf(design.gains, design.period) * Pd)
        out.append(ModalLoop(label=label, inertia=float(lam[k]), achieved=fig))
    return out


def design_miss(design: PIDDesign, modes: list[ModalLoop]) -> float:
    """Largest relative miss of the design over the coupled modes.

    ``max(|bandwidth / target - 1|, |phase margin - target| / target)``; the
    margin's target is the design's achieved margin where the design did not
    place it (``method="pole_cancellation"``).
    """
    pm = (design.phase_margin if design.method == "phase_margin"
          else design.achieved.phase_margin)
    worst = 0.0
    for mode in modes:
        a = mode.achieved
        worst = max(worst, abs(a.bandwidth / design.bandwidth - 1.0),
                    abs(a.phase_margin - pm) / pm)
    return worst
