"""The paper's feasibility conditions eqs. (36)-(37) along a reference, and where they break."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.references.analytic import Reference

if TYPE_CHECKING:
    from qpguide.robot.model import Robot

__all__ = ["FeasibilityReport", "check_feasibility", "FEASIBILITY_LOAD"]

FEASIBILITY_LOAD = 0.5
"""Eqs. (36)-(37) bound each load by half of the wheel limit."""

Array = NDArray[np.float64]
Intervals = tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class FeasibilityReport:
    """The feasibility conditions eqs. (36)-(37) along a reference.

    Loads are ``||J_n rdot_d||_inf`` and ``||J_n phidot_d||_inf`` with ``J_n`` the wheel
    Jacobian normalised by each wheel's limit: each condition reads ``load < 1/2``.

    Attributes
    ----------
    position_load, heading_load : float
        Worst load over the samples, at ``position_time``, ``heading_time`` [s].
    position_margin, heading_margin : float
        ``1/2 - load``; eqs. (36)-(37) hold when both are positive.
    heading_independent : bool
        Whether the position load is the worst case over all robot headings
        (``|rdot_d| max_j |Jl_j| / qdot_max_j``).
    position_intervals, heading_intervals : tuple of (float, float)
        The time intervals ``[start, end]`` [s] of consecutive samples whose load
        is at least 1/2 (eq. (36), resp. (37), fails there); empty when it holds.
    """

    position_load: float
    position_time: float
    heading_load: float
    heading_time: float
    heading_independent: bool
    position_intervals: Intervals = ()
    heading_intervals: Intervals = ()

    @property
    def position_margin(self) -> float:
        return FEASIBILITY_LOAD - self.position_load

    @property
    def heading_margin(self) -> float:
        return FEASIBILITY_LOAD - self.heading_load

    @property
    def feasible(self) -> bool:
        return self.position_margin > 0.0 and self.heading_margin > 0.0

    def describe(self) -> str:
        kind = "any heading" if self.heading_independent else "on the reference heading"
        verdict = "hold" if self.feasible else "are VIOLATED"
        text = (
            f"eqs. (36)-(37) {verdict}: position load {self.position_load:.3f} of the limit "
            f"at t = {self.position_time:.2f} s ({kind}), heading load {self.heading_load:.3f} "
            f"at t = {self.heading_time:.2f} s; both must stay below 0.5"
        )
        for eq, spans in (("36", self.position_intervals), ("37", self.heading_intervals)):
            if spans:
                text += f"; eq. ({eq}) fails over t in " + ", ".join(
                    f"[{a:.2f}, {b:.2f}] s" for a, b in spans)
        return text


def _intervals(ts: Array, bad: NDArray[np.bool_]) -> Intervals:
    """The ``[first, last]`` times of each run of consecutive ``True`` in ``bad``."""
    if not bad.any():
        return ()
    edges = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return tuple((float(ts[a]), float(ts[b])) for a, b in zip(starts, ends, strict=True))


def _samples(reference: Reference, ts: Array) -> tuple[Array, Array, Array]:
    """``rdot_d`` (n, 2), ``phi_d`` (n,) and ``phidot_d`` (n,) at ``ts`` (by the reference's
    vectorised ``samples(times)`` where it has one)."""
    vectorised = getattr(reference, "samples", None)
    if callable(vectorised):
        _, rdot, phi, phidot = vectorised(ts)
        return np.asarray(rdot, dtype=float), np.asarray(phi, dtype=float), np.asarray(
            phidot, dtype=float)
    rdot = np.empty((ts.size, 2))
    phi = np.empty(ts.size)
    phidot = np.empty(ts.size)
    for k, t in enumerate(ts):
        s = reference(float(t))
        rdot[k] = s.rdot
        phi[k] = s.phi
        phidot[k] = s.phidot
    return rdot, phi, phidot


def check_feasibility(robot: Robot, reference: Reference, duration: float, dt: float = 0.01,
                      heading_independent: bool = True) -> FeasibilityReport:
    """Evaluate eqs. (36)-(37) at every ``dt`` over ``[0, duration]``.

    Parameters
    ----------
    duration, dt : float
        Span and sampling step [s].
    heading_independent : bool
        Take the worst case of the position load over every robot heading
        (default; sound while the heading has not converged), or evaluate it
        with the robot on the reference heading ``phi_d(t)``.
    """
    validate.nonnegative("duration", duration, "s")
    validate.positive("dt", dt, "s")
    qmax = robot.qdot_max
    Jl = robot.Jl / qmax[:, None]
    ja_inf = float(np.max(np.abs(robot.Ja / qmax)))
    row_norm = float(np.max(np.hypot(Jl[:, 0], Jl[:, 1])))
    # The last instant may fall up to dt/2 past duration: a sampled reference ends there.
    ts = np.minimum(np.arange(0.0, duration + 0.5 * dt, dt), duration)
    rdot, phi, phidot = _samples(reference, ts)
    vx, vy = rdot[:, 0], rdot[:, 1]
    if heading_independent:
        pl = np.hypot(vx, vy) * row_norm
    else:
        c, sn = np.cos(phi), np.sin(phi)
        body = np.stack([c * vx + sn * vy, -sn * vx + c * vy])  # (2, n)
        pl = np.max(np.abs(Jl @ body), axis=0)
    hl = np.abs(phidot) * ja_inf
    kp, kh = int(np.argmax(pl)), int(np.argmax(hl))
    return FeasibilityReport(float(pl[kp]), float(ts[kp]), float(hl[kh]), float(ts[kh]),
                             heading_independent,
                             _intervals(ts, pl >= FEASIBILITY_LOAD),
                             _intervals(ts, hl >= FEASIBILITY_LOAD))


