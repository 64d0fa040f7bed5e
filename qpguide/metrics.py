"""Per-run metrics: pure functions of a :class:`~qpguide.sim.result.SimResult`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.sim.result import SimResult

__all__ = ["RunMetrics", "compute_metrics", "settling_time", "convergence_order",
           "decided_order", "POSITION_TOL", "HEADING_TOL", "ORDER_MARGIN", "TRIVIAL"]

POSITION_TOL = 0.01
"""Default position tolerance [m]."""
HEADING_TOL = 0.01
"""Default heading tolerance [rad]."""

ORDER_MARGIN = 10.0
"""Default of ``order_margin``: a run tests the convergence order only when both errors
start at least this many times their tolerances (see :func:`decided_order`)."""
TRIVIAL = "trivial"
"""The order of a run that does not test it (:func:`decided_order`)."""

SATURATION_LEVEL = 1.0 - 1e-9
"""A wheel at or above this fraction of its limit counts as at the bound."""


def settling_time(t: NDArray[np.float64], err: NDArray[np.float64], tol: float) -> float:
    """First time after which ``|err|`` stays within ``tol`` [s].

    That is ``t[k + 1]`` for the last sample ``k`` where ``|err| > tol``; ``0``
    if the error never exceeds ``tol``; ``nan`` if it still exceeds it at the
    last sample (not settled).
    """
    above = np.flatnonzero(np.abs(err) > tol)
    if above.size == 0:
        return 0.0
    k = int(above[-1])
    if k == t.size - 1:
        return math.nan
    return float(t[k + 1])


def convergence_order(ts_position: float, ts_heading: float) -> str:
    """Which task settled first: ``"position"``, ``"heading"``, ``"tie"`` or ``"unsettled"``."""
    if math.isnan(ts_position) or math.isnan(ts_heading):
        return "unsettled"
    if ts_position < ts_heading:
        return "position"
    if ts_heading < ts_position:
        return "heading"
    return "tie"


def decided_order(first: str, e_r0: float, e_phi0: float, position_tol: float,
                  heading_tol: float, margin: float = ORDER_MARGIN) -> str:
    """The convergence order a run tests: :func:`convergence_order`, or ``"trivial"``.

    A task whose error starts close to its tolerance settles within a second
    or so whatever the priority (an exponential decay at gain ``K`` needs
    ``ln(e0 / tol) / K``: 1.15 s from ten tolerances at ``K = 2 /s``), so
    "it settled first" says nothing about the law there. The order is
    therefore decided only when both errors start at least ``margin`` times
    their tolerances; otherwise the run is ``"trivial"``.

    Parameters
    ----------
    first : str
        :func:`convergence_order` of the run.
    e_r0, e_phi0 : float
        Initial position [m] and absolute heading [rad] errors.
    position_tol, heading_tol : float
        The settling tolerances [m], [rad].
    margin : float
        Multiple of the tolerances (at least 1; default :data:`ORDER_MARGIN`).
        With ``margin = 1`` only runs where an error starts within its
        tolerance (settling time 0) are trivial.
    """
    validate.number("order_margin", margin, lo=1.0)
    if e_r0 < margin * position_tol or e_phi0 < margin * heading_tol:
        return TRIVIAL
    return first


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run.

    Attributes
    ----------
    settle_position, settle_heading : float
        Settling times [s] (:func:`settling_time`; ``nan`` if not settled).
    first : str
        :func:`convergence_order`.
    iae_position : float
        ``int |e_r| dt`` [m s].
    iae_heading : float
        ``int |e_phi| dt`` [rad s].
    peak_e_r, peak_e_phi : float
        Largest errors over the run [m], [rad].
    growth_e_r, growth_e_phi : float
        Largest error minus the initial error (> 0: the error grew at some
        point; the sign of decoupling loss when only the other task was
        disturbed) [m], [rad].
    final_e_r, final_e_phi : float
        Errors at the end [m], [rad].
    max_bound_ratio : float
        ``max_k,j |qdot_cmd_j| / qdot_max_j``; above 1 the wheel limit was violated.
    saturated_fraction : float
        Fraction of steps on which the controller limited the command.
    bound_use_saturated : float
        Mean of ``max_j |qdot_cmd_j| / qdot_max_j`` over saturated steps: how
        much of the wheel-speed bound a law actually uses while it saturates
        (``nan`` if it never saturates).
    cmd_time_median, cmd_time_p99 : float
        Wall time per ``command`` call [s].
    fallbacks : int
        Solver fallbacks.
    traction_peak : float
        Dynamic plant: peak over the run and the wheels of the demanded ground
        force over ``mu`` times the normal load (> 1: a tyre would slip;
        :mod:`qpguide.sim.plants.dynamic`); ``nan`` for the kinematic plant.
        Contact-physics plant: the measured tangential impulse over ``mu``
        times the normal impulse, per guidance step (1 at gross slip).
    slip_peak, slip_rms : float
        Contact-physics plant: largest and root-mean-square slip speed of the
        wheels over the run [m/s] (:mod:`qpguide.sim.plants.mujoco_`); ``nan``
        for the plants without slip.
    """

    settle_position: float
    settle_heading: float
    first: str
    iae_position: float
    iae_heading: float
    peak_e_r: float
    peak_e_phi: float
    growth_e_r: float
    growth_e_phi: float
    final_e_r: float
    final_e_phi: float
    max_bound_ratio: float
    saturated_fraction: float
    bound_use_saturated: float
    cmd_time_median: float
    cmd_time_p99: float
    fallbacks: int
    traction_peak: float = math.nan
    slip_peak: float = math.nan
    slip_rms: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _iae(t: NDArray[np.float64], e: NDArray[np.float64]) -> float:
    a = np.abs(e)
    return float(np.sum(0.5 * (a[1:] + a[:-1]) * np.diff(t)))


def compute_metrics(result: SimResult, position_tol: float = POSITION_TOL,
                    heading_tol: float = HEADING_TOL) -> RunMetrics:
    """Compute :class:`RunMetrics` of one run.

    Parameters
    ----------
    result : SimResult
    position_tol : float
        Position tolerance [m] for the settling time.
    heading_tol : float
        Heading tolerance [rad].
    """
    validate.positive("position_tol", position_tol, "m")
    validate.positive("heading_tol", heading_tol, "rad")
    t = result.t
    ts_p = settling_time(t, result.e_r, position_tol)
    ts_h = settling_time(t, result.e_phi, heading_tol)
    load = np.max(np.abs(result.qdot_cmd) / result.qdot_max, axis=1)
    sat = result.saturated
    abs_phi = np.abs(result.e_phi)
    st = result.solve_time
    return RunMetrics(
        settle_position=ts_p,
        settle_heading=ts_h,
        first=convergence_order(ts_p, ts_h),
        iae_position=_iae(t, result.e_r),
        iae_heading=_iae(t, result.e_phi),
        peak_e_r=float(result.e_r.max()),
        peak_e_phi=float(abs_phi.max()),
        growth_e_r=float(result.e_r.max() - result.e_r[0]),
        growth_e_phi=float(abs_phi.max() - abs_phi[0]),
        final_e_r=float(result.e_r[-1]),
        final_e_phi=float(abs_phi[-1]),
        max_bound_ratio=float(load.max()),
        saturated_fraction=float(np.mean(sat)),
        bound_use_saturated=float(load[sat].mean()) if sat.any() else math.nan,
        cmd_time_median=float(np.median(st)),
        cmd_time_p99=float(np.percentile(st, 99)),
        fallbacks=int(result.fallbacks),
        traction_peak=float(result.meta.get("traction_peak", math.nan)),
        slip_peak=float(result.meta.get("slip_peak", math.nan)),
        slip_rms=float(result.meta.get("slip_rms", math.nan)),
    )
