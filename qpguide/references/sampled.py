"""References from samples ``(t, x, y, phi)``: a planner's path, a logged run, a CSV file."""

from __future__ import annotations

import bisect
from pathlib import Path as FilePath
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.errors import InvalidInputError
from qpguide.references.analytic import RefSample

__all__ = ["SampledReference", "from_samples", "load_samples", "MIN_SAMPLES", "TIME_TOL"]

Array = NDArray[np.float64]

MIN_SAMPLES = 4
"""Fewest samples a cubic spline with a not-a-knot end needs."""

TIME_TOL = 1e-9
"""Relative slack [-] of the time axis: a query within ``TIME_TOL * max(1, duration)``
seconds past the last sample (the rounding of ``k dt``) reads the last sample."""

FIELDS = ("t", "x", "y", "phi")
"""The columns of a samples file: time [s], position [m], heading [rad]."""


class SampledReference:
    """A :data:`~qpguide.references.analytic.Reference` interpolated through samples
    (:func:`from_samples`, :func:`load_samples`).

    Attributes
    ----------
    duration : float
        Time of the last sample [s] (the samples start at ``t = 0``).
    hold_last : bool
        Past ``duration`` the last pose is held at zero velocity; otherwise a
        query there raises :class:`~qpguide.errors.InvalidInputError`.
    source : str
        Where the samples came from (a file name, or ``"samples"``).
    times : (n,) array
        The sample times [s].
    """

    name = "samples"

    def __init__(self, t: Array, pose: Array, *, hold_last: bool, source: str) -> None:
        from scipy.interpolate import CubicSpline

        end: Any = ((1, np.zeros(3)) if hold_last else "not-a-knot")
        self.spline = CubicSpline(t, pose, axis=0, bc_type=("not-a-knot", end))
        self.times = t
        self.duration = float(t[-1])
        self.hold_last = hold_last
        self.source = source
        self._breaks = t.tolist()
        # c[m, i, :] is the coefficient of (t - t_i)^(3 - m) on interval i: plain floats, so
        # one sample costs a bisection and three Horner steps, not four scipy calls.
        c = self.spline.c
        self._coef = [[c[:, i, d].tolist() for d in range(3)] for i in range(c.shape[1])]
        self._last = pose[-1].tolist()
        self._slack = TIME_TOL * max(1.0, self.duration)

    def __repr__(self) -> str:
        return (f"SampledReference({self.times.size} samples from {self.source}, duration "
                f"{self.duration:g} s, hold_last={self.hold_last})")

    def _interval(self, t: float) -> tuple[int, float] | None:
        """``(i, t - t_i)`` of the interval holding ``t``; ``None`` past the end when held."""
        t = float(t)
        if not t >= 0.0:
            raise InvalidInputError(f"{self.source}: the reference is sampled from t = 0 s; "
                                    f"queried at t = {t} s")
        if t > self.duration:
            if t > self.duration + self._slack:
                if self.hold_last:
                    return None
                raise InvalidInputError(
                    f"{self.source}: queried at t = {t:.6g} s, past the last sample at "
                    f"t = {self.duration:.6g} s; give samples up to the run's duration, "
                    "shorten the run, or use hold_last=True to hold the last pose at rest")
            t = self.duration
        i = min(bisect.bisect_right(self._breaks, t) - 1, len(self._coef) - 1)
        return i, t - self._breaks[i]

    def __call__(self, t: float) -> RefSample:
        hit = self._interval(t)
        if hit is None:
            x, y, phi = self._last
            return RefSample((x, y), (0.0, 0.0), phi, 0.0)
        i, h = hit
        out = []
        for a, b, c, d in self._coef[i]:
            out.append((((a * h + b) * h + c) * h + d, (3.0 * a * h + 2.0 * b) * h + c))
        (x, vx), (y, vy), (phi, w) = out
        return RefSample((x, y), (vx, vy), phi, w)

    def acceleration(self, t: float) -> tuple[tuple[float, float], float]:
        """``(rddot_d, phiddot_d)`` at ``t`` (zero while the last pose is held)."""
        hit = self._interval(t)
        if hit is None:
            return (0.0, 0.0), 0.0
        i, h = hit
        ax, ay, aphi = (6.0 * a * h + 2.0 * b for a, b, _, _ in self._coef[i])
        return (ax, ay), aphi

    def samples(self, times: ArrayLike) -> tuple[Array, Array, Array, Array]:
        """``r_d`` (n, 2), ``rdot_d`` (n, 2), ``phi_d`` (n,), ``phidot_d`` (n,) at ``times``
        (vectorised: equal to calling the reference to rounding)."""
        ts = np.asarray(times, dtype=float)
        for bad in (ts[~(ts >= 0.0)][:1], ts[ts > self.duration + self._slack][:1]):
            if bad.size:
                self._interval(float(bad[0]))  # raises, unless held
        inside = np.minimum(ts, self.duration)
        pose = self.spline(inside)
        vel = self.spline(inside, 1)
        held = ts > self.duration + self._slack
        if held.any():
            pose[held] = self._last
            vel[held] = 0.0
        return pose[:, :2], vel[:, :2], pose[:, 2], vel[:, 2]


def _fail(source: str, row: int | None, what: str, fix: str) -> InvalidInputError:
    where = f"{source}: row {row}: " if row is not None else f"{source}: "
    return InvalidInputError(f"{where}{what}; {fix}")


def from_samples(t: ArrayLike, x: ArrayLike, y: ArrayLike, phi: ArrayLike, *,
                 hold_last: bool = False, source: str | None = None) -> SampledReference:
    """A reference through the samples ``(t_i, x_i, y_i, phi_i)``.

    The interpolant is :class:`scipy.interpolate.CubicSpline` of ``x``, ``y`` and the
    unwrapped ``phi``: *not-a-knot* at the start and, with ``hold_last=False``, at the end;
    with ``hold_last=True`` *clamped* to zero velocity at the last sample, so holding the
    last pose keeps ``rdot_d`` and ``phidot_d`` continuous.

    Parameters
    ----------
    t : (n,) array_like
        Sample times [s], strictly increasing from ``t_0 = 0``.
    x, y : (n,) array_like
        Desired position [m].
    phi : (n,) array_like
        Desired heading [rad]; unwrapped before the fit.
    hold_last : bool
        Past the last sample, hold its pose at zero velocity; ``False``: a query
        past it is an error (the MPC previews the reference a horizon past the run).
    source : str, optional
        Named in every error (a file name); default ``"samples"``.

    Raises
    ------
    InvalidInputError
        Fewer than :data:`MIN_SAMPLES` samples, arrays of different lengths or
        not one-dimensional, a NaN or infinite value, a first time other than
        0, or times that do not increase; the message names the source, the
        row (counted from 0) and the fix.
    """
    src = "samples" if source is None else str(source)
    if not isinstance(hold_last, bool):
        raise _fail(src, None, f"hold_last must be True or False, got {hold_last!r}",
                    "pass a bool")
    cols = {}
    for name, v in zip(FIELDS, (t, x, y, phi), strict=True):
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise _fail(src, None, f"column {name!r} is not numeric", "give numbers") from None
        if a.ndim != 1:
            raise _fail(src, None, f"column {name!r} must be one-dimensional, got shape "
                        f"{a.shape}", "give one value per sample")
        cols[name] = a
    lengths = {k: v.size for k, v in cols.items()}
    if len(set(lengths.values())) != 1:
        raise _fail(src, None, "the columns have different lengths "
                    + ", ".join(f"{k} {n}" for k, n in lengths.items()),
                    "give t, x, y and phi one value per sample each")
    n = lengths["t"]
    if n < MIN_SAMPLES:
        raise _fail(src, None, f"{n} sample(s); the cubic spline needs at least "
                    f"{MIN_SAMPLES}", "give more samples (e.g. resample the path)")
    for name, a in cols.items():
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            r = int(bad[0])
            raise _fail(src, r, f"{name} = {a[r]} is not finite",
                        "remove the row or give a finite value")
    ts = cols["t"]
    if ts[0] != 0.0:
        raise _fail(src, 0, f"the first time is t = {ts[0]:.6g} s; a run starts at t = 0",
                    "shift the times so that the first is 0 (t - t[0])")
    steps = np.diff(ts)
    bad = np.flatnonzero(~(steps > 0.0))
    if bad.size:
        r = int(bad[0]) + 1
        kind = "repeats" if steps[r - 1] == 0.0 else "goes back from"
        raise _fail(src, r, f"t = {ts[r]:.6g} s {kind} the time of row {r - 1} "
                    f"({ts[r - 1]:.6g} s)", "times must increase strictly: sort the rows and "
                    "drop duplicate times")
    pose = np.column_stack([cols["x"], cols["y"], np.unwrap(cols["phi"])])
    return SampledReference(ts, pose, hold_last=hold_last, source=src)


def load_samples(path: str | FilePath, *, hold_last: bool = False) -> SampledReference:
    """Read samples from ``path`` and fit :func:`from_samples` to them.

    Parameters
    ----------
    path : str or Path
        ``.csv``: a header line ``t,x,y,phi`` (in that order; spaces around
        the commas allowed), then one sample per line, ``phi`` in radians.
        ``.npz``: arrays ``t``, ``x``, ``y``, ``phi`` (no pickles).
    hold_last : bool
        As for :func:`from_samples`.

    Raises
    ------
    InvalidInputError
        An unknown extension, a wrong header or missing array, a line that is not
        four numbers, or bad samples (:func:`from_samples`), naming the file, the
        row (from 0: line 2 of a CSV file is row 0) and the fix.
    OSError
        The file cannot be read.
    """
    p = FilePath(path)
    src = str(p)
    suffix = p.suffix.lower()
    if suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in FIELDS if k not in z.files]
            if missing:
                raise _fail(src, None, f"no array(s) {', '.join(missing)} (found "
                            f"{', '.join(z.files) or 'none'})",
                            "save the arrays t, x, y, phi (np.savez(path, t=..., x=..., ...))")
            cols = [z[k] for k in FIELDS]
        return from_samples(*cols, hold_last=hold_last, source=src)
    if suffix != ".csv":
        raise _fail(src, None, f"unknown extension {p.suffix!r}",
                    "use a .csv file (header t,x,y,phi) or a .npz file (arrays t, x, y, phi)")
    lines = p.read_text().splitlines()
    header = [h.strip() for h in lines[0].split(",")] if lines else []
    if header != list(FIELDS):
        raise _fail(src, None, f"line 1: the header is {lines[0]!r}" if lines else "empty",
                    "the first line must be t,x,y,phi (time [s], x [m], y [m], phi [rad])")
    rows: list[list[float]] = []
    for i, line in enumerate(lines[1:]):
        if not line.strip():
            continue
        parts = line.split(",")
        try:
            values = [float(v) for v in parts]
        except ValueError:
            values = []
        if len(values) != 4:
            raise _fail(src, len(rows), f"line {i + 2} is {line!r}, not four numbers",
                        "write t,x,y,phi as four comma-separated numbers per line")
        rows.append(values)
    a = np.array(rows, dtype=float).reshape(-1, 4)
    return from_samples(a[:, 0], a[:, 1], a[:, 2], a[:, 3], hold_last=hold_last, source=src)
