"""Margins, bandwidth and rise time of a discrete SISO loop, on our own frequency grid.

python-control 0.10.2's ``margin()`` can report a wrong gain margin for discrete-time
systems and its ``bandwidth()`` refuses them, so every figure here comes from the loop's
frequency response ``L(exp(j w Ts))`` on a dense logarithmic grid up to the Nyquist
frequency, each crossing refined by root finding on the exact response. Only the
transfer-function algebra, the discretisation and the step response come from
python-control. :func:`closed_loop_bandwidth` is also the gain design's -3 dB routine.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

__all__ = ["LoopFigures", "analyse_loop", "closed_loop_bandwidth", "frequency_response",
           "rise_time", "GRID_POINTS", "MAX_RESPONSE_SAMPLES"]

GRID_POINTS = 4000
"""Points of the logarithmic frequency grid."""

MAX_RESPONSE_SAMPLES = 20_000
"""Most samples of the step response :func:`rise_time` simulates: its horizon of 12 time
constants of the slowest closed-loop pole would be millions of samples for a pole within
1e-6 of the unit circle. Past the cap the rise time is ``nan`` unless the response has
already crossed 90 %."""


def frequency_response(sys: Any, w: NDArray[np.float64] | float) -> Any:
    """``sys(exp(j w Ts))`` of a discrete transfer function [complex]."""
    z = np.exp(1j * np.asarray(w, dtype=float) * sys.dt)
    num = np.polyval(np.asarray(sys.num[0][0], dtype=float), z)
    den = np.polyval(np.asarray(sys.den[0][0], dtype=float), z)
    return num / den


@dataclass(frozen=True)
class LoopFigures:
    """What a discrete loop achieves.

    Attributes
    ----------
    crossover : float
        Gain crossover ``|L| = 1`` with the smallest phase margin [rad/s] (nan if none).
    phase_margin : float
        ``180 + arg L`` there [deg] (inf if ``|L|`` never crosses 1).
    phase_crossover : float
        Frequency of the smallest gain margin [rad/s] (nan if none below Nyquist).
    gain_margin : float
        ``1 / |L|`` where ``L`` crosses the negative real axis (inf if it does not).
    bandwidth : float
        Closed-loop -3 dB bandwidth of ``L / (1 + L)`` [rad/s] (nan if never below).
    rise_time : float
        10-90 % rise time of the closed-loop step response [s].
    stable : bool
        Every closed-loop pole strictly inside the unit circle.
    """

    crossover: float
    phase_margin: float
    phase_crossover: float
    gain_margin: float
    bandwidth: float
    rise_time: float
    stable: bool

    def describe(self) -> str:
        return (f"crossover {self.crossover:.2f} rad/s, phase margin {self.phase_margin:.1f} "
                f"deg, gain margin {_db(self.gain_margin)}, bandwidth {self.bandwidth:.2f} "
                f"rad/s, rise time {self.rise_time * 1e3:.1f} ms"
                + ("" if self.stable else ", UNSTABLE"))


def _db(g: float) -> str:
    return "inf" if not math.isfinite(g) else f"{20 * math.log10(g):.1f} dB"


def rise_time(closed_loop: Any, horizon: float | None = None) -> float:
    """10-90 % rise time of a discrete closed loop's unit step response [s]."""
    import control

    Ts = closed_loop.dt
    poles = np.abs(control.poles(closed_loop))
    slowest = float(poles.max()) if poles.size else 0.0
    if horizon is None:
        tau = -Ts / math.log(slowest) if 0 < slowest < 1 else 100 * Ts
        horizon = max(200 * Ts, 12 * tau)
    steps = horizon / Ts
    n = MAX_RESPONSE_SAMPLES if not steps < MAX_RESPONSE_SAMPLES else int(math.ceil(steps)) + 1
    resp = control.step_response(closed_loop, T=np.arange(n) * Ts)
    y = np.asarray(resp.outputs, dtype=float).ravel()
    final = float(y[-1])
    if not math.isfinite(final) or final == 0:
        return math.nan
    if n == MAX_RESPONSE_SAMPLES and not steps < MAX_RESPONSE_SAMPLES:
        # Truncated: the end is not the final value; use the DC gain if it is known.
        dc = complex(control.dcgain(closed_loop)) if closed_loop.ninputs == 1 else math.nan
        final = float(dc.real) if isinstance(dc, complex) and math.isfinite(dc.real) else final
        if not (final and np.any(y / final >= 0.9)):
            return math.nan
    t = np.arange(n) * Ts

    def cross(level: float) -> float:
        k = int(np.argmax(y / final >= level))
        if k == 0:
            return 0.0
        y0, y1 = y[k - 1] / final, y[k] / final
        return float(t[k - 1] + (level - y0) / (y1 - y0) * Ts)

    return cross(0.9) - cross(0.1)


def closed_loop_bandwidth(loop_response: Callable[[Any], Any], grid: NDArray[np.float64],
                          dc_gain: float, grid_response: Any = None) -> float | None:
    """-3 dB frequency of the closed loop ``L / (1 + L)`` [rad/s]: the first grid frequency
    where ``|L / (1 + L)|`` falls below ``dc_gain / sqrt(2)``, refined by root finding
    between it and its predecessor (the grid's first point if it is already below).

    Parameters
    ----------
    loop_response : callable
        ``w -> L(exp(j w Ts))`` for a frequency or an array of them [rad/s].
    grid : array
        Increasing frequencies [rad/s].
    dc_gain : float
        ``|L / (1 + L)|`` at zero frequency (1 with an integrator).
    grid_response : complex array, optional
        ``loop_response(grid)``, if the caller has it already.

    Returns
    -------
    float or None
        ``None`` if the response never falls below the level on the grid.
    """
    level = dc_gain / math.sqrt(2.0)
    Lw = loop_response(grid) if grid_response is None else grid_response
    below = np.flatnonzero(np.abs(Lw / (1.0 + Lw)) < level)
    if not below.size:
        return None
    kb = int(below[0])
    if kb == 0:
        return float(grid[0])

    def tmag(x: float) -> float:
        v = loop_response(x)
        # numpy's ufunc, as on the grid: the scalar abs() of a numpy complex rounds its
        # hypot differently in the last bit.
        return float(np.abs(v / (1.0 + v)) - level)

    return float(brentq(tmag, grid[kb - 1], grid[kb]))


def analyse_loop(loop: Any, w_min: float | None = None) -> LoopFigures:
    """Margins and bandwidth of the discrete loop gain ``loop`` (python-control TF).

    Parameters
    ----------
    loop : control.TransferFunction
        Discrete-time SISO loop gain ``L(z) = C(z) P(z)``.
    w_min : float, optional
        Lowest grid frequency [rad/s]; default ``1e-4`` of Nyquist.
    """
    import control

    Ts = float(loop.dt)
    w_nyq = math.pi / Ts
    w_lo = w_nyq * 1e-4 if w_min is None else w_min
    w = np.geomspace(w_lo, w_nyq * (1 - 1e-9), GRID_POINTS)
    Lw = frequency_response(loop, w)

    def mag1(x: float) -> float:
        return float(abs(frequency_response(loop, x))) - 1.0

    def imag(x: float) -> float:
        return float(np.imag(frequency_response(loop, x)))

    # Gain crossovers.
    g = np.abs(Lw) - 1.0
    crossings = [brentq(mag1, w[k], w[k + 1]) for k in np.flatnonzero(g[:-1] * g[1:] < 0)]
    pm, wc = math.inf, math.nan
    for x in crossings:
        m = 180.0 + math.degrees(float(np.angle(frequency_response(loop, x))))
        m = (m + 180.0) % 360.0 - 180.0
        if m < pm:
            pm, wc = m, x
    # Phase crossovers: L on the negative real axis.
    im = np.imag(Lw)
    gm, wpc = math.inf, math.nan
    for k in np.flatnonzero(im[:-1] * im[1:] < 0):
        x = brentq(imag, w[k], w[k + 1])
        v = frequency_response(loop, x)
        if np.real(v) < 0:
            m = 1.0 / float(abs(v))
            if m < gm:
                gm, wpc = m, x
    closed = control.feedback(loop, 1)
    stable = bool(np.all(np.abs(control.poles(closed)) < 1.0))
    t0 = float(abs(frequency_response(closed, 0.0)))
    found = closed_loop_bandwidth(lambda x: frequency_response(loop, x), w, t0, Lw)
    bw = math.nan if found is None else found
    return LoopFigures(crossover=wc, phase_margin=pm, phase_crossover=wpc, gain_margin=gm,
                       bandwidth=bw, rise_time=rise_time(closed) if stable else math.nan,
                       stable=stable)
