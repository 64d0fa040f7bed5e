"""Per-run metrics: pure functions of a :class:`~qpguide.sim.result.SimResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.sim.batch import BatchResult
from qpguide.sim.result import SimResult

__all__ = ["RunMetrics", "MetricSeries", "series_metrics", "batch_series", "compute_metrics",
           "settling_time", "convergence_order", "decided_order", "POSITION_TOL", "HEADING_TOL",
           "ORDER_MARGIN", "TRIVIAL"]

POSITION_TOL = 0.01
"""Default position tolerance [m]."""
HEADING_TOL = 0.01
"""Default heading tolerance [rad]."""

ORDER_MARGIN = 10.0
"""Default ``margin`` (study key ``order_margin``) of :func:`decided_order`."""
TRIVIAL = "trivial"
"""The order of a run that does not test it (:func:`decided_order`)."""


def settling_time(t: NDArray[np.float64], err: NDArray[np.float64], tol: float) -> float:
    """First time after which ``|err|`` stays within ``tol`` [s]: ``t[k + 1]`` for the last
    sample ``k`` above ``tol``; ``0`` if none is, ``nan`` if the last one is."""
    return float(_settling_times(t, np.asarray(err)[:, None], tol)[0])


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
    """The convergence order a run tests: ``first``, or ``"trivial"`` unless both errors
    start at least ``margin`` times their tolerances (a task that starts near its
    tolerance settles quickly whatever the priority, in ``ln(e0 / tol) / K``).

    Parameters
    ----------
    first : str
        :func:`convergence_order` of the run.
    e_r0, e_phi0 : float
        Initial position [m] and absolute heading [rad] errors.
    position_tol, heading_tol : float
        The settling tolerances [m], [rad].
    margin : float
        Multiple of the tolerances, at least 1 (1: only runs that start settled
        are trivial).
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
    iae_position, iae_heading : float
        ``int |e_r| dt`` [m s] and ``int |e_phi| dt`` [rad s].
    peak_e_r, peak_e_phi : float
        Largest errors [m], [rad], on the motor-driven plants also between the
        guidance instants.
    growth_e_r, growth_e_phi : float
        Peak minus initial error [m], [rad] (> 0: the error grew, a loss of
        decoupling when only the other task was disturbed).
    final_e_r, final_e_phi : float
        Errors at the end [m], [rad].
    max_bound_ratio : float
        ``max_k,j |qdot_cmd_j| / qdot_max_j``; above 1 the wheel limit was violated.
    saturated_fraction : float
        Fraction of steps on which the controller limited the command.
    bound_use_saturated : float
        Mean of ``max_j |qdot_cmd_j| / qdot_max_j`` over the saturated steps
        (``nan`` if none).
    cmd_time_median, cmd_time_p99 : float
        Wall time per ``command`` call [s]; for a run of a batch, its share of
        the batch's whole step, so both are equal.
    fallbacks : int
        Solver fallbacks.
    traction_peak : float
        Peak demanded ground force over ``mu`` times the normal load (dynamic
        plant; > 1: a tyre would slip), or measured tangential over ``mu``
        times normal impulse (contact physics; 1 at gross slip); else ``nan``.
    slip_peak, slip_rms : float
        Largest and root-mean-square wheel slip speed [m/s] (contact physics;
        else ``nan``).
    command_tv : float
        Control effort, the total variation of the wheel commands from rest:
        ``sum_k sum_j |qdot_cmd[k, j] - qdot_cmd[k-1, j]| / qdot_max_j / N``
        (``qdot_cmd[-1] = 0``; one swing from limit to limit adds 2).
    peak_wheel_accel : float
        ``max_k,j |qdot_cmd[k, j] - qdot_cmd[k-1, j]| / dt`` [rad/s^2], from rest.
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
    command_tv: float = math.nan
    peak_wheel_accel: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """The fields by name (``dataclasses.asdict`` without its deep copies)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class MetricSeries:
    """What the metrics are computed from, for ``B`` runs on one time grid (time down the
    first axis, one column per run).

    Attributes
    ----------
    t : (K+1,) array
        Time [s].
    e_r, e_phi : (K+1, B) arrays
        Position error norm [m] and wrapped heading error [rad].
    load : (K, B) array
        ``max_j |qdot_cmd_j| / qdot_max_j`` per step.
    saturated : (K, B) bool array
        The law limited the command on the step.
    solve_time : (K, B) array
        Wall time per command [s].
    change_load, change_peak : (K, B) arrays
        Step ``k``'s term of ``command_tv``, and of ``peak_wheel_accel`` times
        ``dt`` [rad/s] (:class:`RunMetrics`).
    fallbacks : (B,) int array
    traction_peak, slip_peak, slip_rms : (B,) arrays
        The plant's measurements (NaN where the plant has none).
    peak_e_r_between, peak_e_phi_between : (B,) arrays
        The largest ``e_r`` and ``|e_phi|`` between the guidance instants
        (motor-driven plants; else NaN).
    """

    t: NDArray[np.float64]
    e_r: NDArray[np.float64]
    e_phi: NDArray[np.float64]
    load: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    solve_time: NDArray[np.float64]
    change_load: NDArray[np.float64]
    change_peak: NDArray[np.float64]
    fallbacks: NDArray[np.int64]
    traction_peak: NDArray[np.float64]
    slip_peak: NDArray[np.float64]
    slip_rms: NDArray[np.float64]
    peak_e_r_between: NDArray[np.float64] | None = None
    peak_e_phi_between: NDArray[np.float64] | None = None

    @classmethod
    def of_result(cls, result: SimResult) -> MetricSeries:
        """The series of one run (``B = 1``)."""
        q = result.qdot_cmd
        load = np.max(np.abs(q) / result.qdot_max, axis=1)
        dq = np.abs(np.diff(q, axis=0, prepend=np.zeros((1, q.shape[1]))))  # from rest
        n = max(q.shape[1], 1)
        meta = result.meta

        def one(key: str) -> NDArray[np.float64]:
            return np.array([float(meta.get(key, math.nan))])

        return cls(t=result.t, e_r=result.e_r[:, None], e_phi=result.e_phi[:, None],
                   load=load[:, None], saturated=np.asarray(result.saturated)[:, None],
                   solve_time=result.solve_time[:, None],
                   change_load=(_time_sum((dq / result.qdot_max).T) / n)[:, None],
                   change_peak=np.max(dq, axis=1)[:, None],
                   fallbacks=np.array([int(result.fallbacks)]),
                   traction_peak=one("traction_peak"), slip_peak=one("slip_peak"),
                   slip_rms=one("slip_rms"), peak_e_r_between=one("peak_e_r_between"),
                   peak_e_phi_between=one("peak_e_phi_between"))


def batch_series(batch: BatchResult) -> MetricSeries:
    """The series of every run of a :func:`~qpguide.sim.batch.simulate_batch` batch."""
    B = len(batch)
    nan = np.full(B, math.nan)
    return MetricSeries(t=batch.t, e_r=batch.e_r, e_phi=batch.e_phi, load=batch.load,
                        saturated=batch.saturated, solve_time=batch.solve_time,
                        change_load=batch.change_load, change_peak=batch.change_peak,
                        fallbacks=np.zeros(B, dtype=np.int64), traction_peak=nan,
                        slip_peak=nan, slip_rms=nan)


def _settling_times(t: NDArray[np.float64], err: NDArray[np.float64], tol: float
                    ) -> NDArray[np.float64]:
    """:func:`settling_time` of every column of ``err`` (K+1, B)."""
    above = np.abs(err) > tol
    n = err.shape[0]
    last = n - 1 - np.argmax(above[::-1], axis=0)  # last index above tol (if any)
    out = np.where(last == n - 1, math.nan, t[np.minimum(last + 1, n - 1)])
    return np.where(above.any(axis=0), out, 0.0)


def _iae_rows(t: NDArray[np.float64], e: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.abs(e)
    return _time_sum(0.5 * (a[1:] + a[:-1]) * np.diff(t)[:, None])


def _time_sum(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Column sums of ``x`` (K, B), first row to last (``np.sum`` sums one column pairwise,
    several row by row: a run's sum would depend on its batch)."""
    return np.cumsum(x, axis=0)[-1] if x.shape[0] else np.zeros(x.shape[1])


def series_metrics(series: MetricSeries, position_tol: float = POSITION_TOL,
                   heading_tol: float = HEADING_TOL) -> list[RunMetrics]:
    """:class:`RunMetrics` of each run of ``series``: the one implementation of the metrics.

    Parameters
    ----------
    series : MetricSeries
    position_tol, heading_tol : float
        Tolerances of the settling times [m], [rad].
    """
    validate.positive("position_tol", position_tol, "m")
    validate.positive("heading_tol", heading_tol, "rad")
    t = series.t
    dt = float(t[1] - t[0])
    ts_p = _settling_times(t, series.e_r, position_tol)
    ts_h = _settling_times(t, series.e_phi, heading_tol)
    iae_p = _iae_rows(t, series.e_r)
    iae_h = _iae_rows(t, series.e_phi)
    abs_phi = np.abs(series.e_phi)
    peak_r = series.e_r.max(axis=0)
    peak_phi = abs_phi.max(axis=0)
    if series.peak_e_r_between is not None:  # fmax: NaN where the plant has no finer grid
        peak_r = np.fmax(peak_r, series.peak_e_r_between)
    if series.peak_e_phi_between is not None:
        peak_phi = np.fmax(peak_phi, series.peak_e_phi_between)
    load, sat = series.load, series.saturated
    max_load = load.max(axis=0)
    n_sat = sat.sum(axis=0)
    sat_frac = n_sat / sat.shape[0]
    st_med = np.median(series.solve_time, axis=0)
    st_p99 = np.percentile(series.solve_time, 99, axis=0)
    tv = _time_sum(series.change_load)
    accel = series.change_peak.max(axis=0) / dt
    out = []
    for i in range(load.shape[1]):
        # the mean numpy takes of the saturated steps alone (as compute_metrics always did)
        use = float(load[:, i][sat[:, i]].mean()) if n_sat[i] > 0 else math.nan
        out.append(RunMetrics(
            settle_position=float(ts_p[i]),
            settle_heading=float(ts_h[i]),
            first=convergence_order(float(ts_p[i]), float(ts_h[i])),
            iae_position=float(iae_p[i]),
            iae_heading=float(iae_h[i]),
            peak_e_r=float(peak_r[i]),
            peak_e_phi=float(peak_phi[i]),
            growth_e_r=float(peak_r[i] - series.e_r[0, i]),
            growth_e_phi=float(peak_phi[i] - abs_phi[0, i]),
            final_e_r=float(series.e_r[-1, i]),
            final_e_phi=float(abs_phi[-1, i]),
            max_bound_ratio=float(max_load[i]),
            saturated_fraction=float(sat_frac[i]),
            bound_use_saturated=use,
            cmd_time_median=float(st_med[i]),
            cmd_time_p99=float(st_p99[i]),
            fallbacks=int(series.fallbacks[i]),
            traction_peak=float(series.traction_peak[i]),
            slip_peak=float(series.slip_peak[i]),
            slip_rms=float(series.slip_rms[i]),
            command_tv=float(tv[i]),
            peak_wheel_accel=float(accel[i]),
        ))
    return out


def compute_metrics(result: SimResult, position_tol: float = POSITION_TOL,
                    heading_tol: float = HEADING_TOL) -> RunMetrics:
    """Compute :class:`RunMetrics` of one run (:func:`series_metrics` of its series, with
    the same tolerances [m], [rad])."""
    return series_metrics(MetricSeries.of_result(result), position_tol, heading_tol)[0]
