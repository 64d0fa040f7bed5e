"""Closed-form geometry of the level-2 problems of :mod:`qpguide.guidance.lexqp.backend`:
exact projections onto an interval or a polygon, and the pull of a level-1 solution
into the box.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["pull_factor", "clamp_to_interval", "project_onto_polygon", "FAR"]

FAR = 1e6
"""A projection target farther than this many polygon sizes is moved in along its ray
(:func:`project_onto_polygon`)."""


def pull_factor(rows: list[list[float]], x: list[float], anchor: list[float],
                 lo: list[float], hi: list[float]) -> float:
    """The largest ``s`` in ``[0, 1]`` with ``lo <= rows (anchor + s (x - anchor)) <= hi`` (a
    ratio test per wheel; ``anchor`` must be in the box; plain floats are faster for N <= 8)."""
    x0, x1, x2 = x
    a0, a1, a2 = anchor
    s = 1.0
    for (r0, r1, r2), lj, hj in zip(rows, lo, hi, strict=True):
        pj = r0 * a0 + r1 * a1 + r2 * a2
        qj = r0 * x0 + r1 * x1 + r2 * x2
        if qj > hj and qj > pj:
            s = min(s, (hj - pj) / (qj - pj))
        elif qj < lj and qj < pj:
            s = min(s, (lj - pj) / (qj - pj))
    return max(s, 0.0)


def clamp_to_interval(a: Sequence[float], lo: Sequence[float], hi: Sequence[float],
                      target: float, feasible: float) -> float:
    """Exact solution of ``min (z - target)^2  s.t.  lo <= a z <= hi`` (one variable):
    ``target`` clamped to the interval the rows leave; ``feasible`` (a point known to
    satisfy them) if rounding empties it."""
    zl, zh = -math.inf, math.inf
    for aj, lj, hj in zip(a, lo, hi, strict=True):
        if aj > 0.0:
            zl, zh = max(zl, lj / aj), min(zh, hj / aj)
        elif aj < 0.0:
            zl, zh = max(zl, hj / aj), min(zh, lj / aj)
    if zl > zh:
        return feasible
    return min(max(target, zl), zh)


def project_onto_polygon(A: Sequence[Sequence[float]], lo: Sequence[float],
                         hi: Sequence[float], p: Sequence[float], feasible: Sequence[float],
                         tol: float = 1e-12) -> tuple[float, float]:
    """Exact solution of ``min |v - p|^2  s.t.  lo <= A v <= hi`` for ``v`` in the plane.

    An outside ``p`` violates a line active at the closest point ``v*``, and ``v*``
    is the point of that line's edge closest to ``p``: for each violated line the
    foot of ``p`` clamped to its edge; the solution is the closest of these.
    ``feasible`` (a point known to satisfy the rows) is returned if rounding leaves
    every edge empty, or for a non-finite ``p``; a target farther than :data:`FAR`
    polygon sizes is first moved in along its ray from ``feasible``.

    Parameters
    ----------
    A : (N, 2) sequence
    lo, hi : (N,) sequences
    p, feasible : (2,) sequences
    tol : float
        Feasibility tolerance, in the units of ``A v``.
    """
    px, py = p
    if not (math.isfinite(px) and math.isfinite(py)):
        return (float(feasible[0]), float(feasible[1]))
    fx, fy = float(feasible[0]), float(feasible[1])
    ex, ey = px - fx, py - fy
    dist = math.hypot(ex, ey)
    # The polygon's size only matters for a far target: the cheap lower bound first.
    if dist > FAR * max(1.0, abs(fx), abs(fy)):
        size = max(1.0, abs(fx), abs(fy), *(
            max(abs(lj), abs(hj)) / math.hypot(a0, a1)
            for (a0, a1), lj, hj in zip(A, lo, hi, strict=True)
            if (a0 != 0.0 or a1 != 0.0) and math.isfinite(lj) and math.isfinite(hj)))
        if dist > FAR * size:
            k = FAR * size / dist
            px, py = fx + ex * k, fy + ey * k
    lines: list[tuple[float, float, float]] = []  # a . v <= b, outward normal a
    violated: list[int] = []
    for (a0, a1), lj, hj in zip(A, lo, hi, strict=True):
        if a0 == 0.0 and a1 == 0.0:
            continue
        av = a0 * px + a1 * py
        if av > hj + tol:
            violated.append(len(lines))
        elif av < lj - tol:
            violated.append(len(lines) + 1)
        lines.append((a0, a1, hj))
        lines.append((-a0, -a1, -lj))
    if not violated:
        return (px, py)
    best, best_d = (float(feasible[0]), float(feasible[1])), math.inf
    for i in violated:
        a0, a1, b = lines[i]
        nn = a0 * a0 + a1 * a1
        f = (a0 * px + a1 * py - b) / nn
        x0, y0 = px - f * a0, py - f * a1  # foot of p on line i
        u0, u1 = -a1, a0  # direction of line i
        tmin, tmax = -math.inf, math.inf
        for k, (c0, c1, e) in enumerate(lines):
            if k == i:
                continue
            cu = c0 * u0 + c1 * u1
            slack = e - (c0 * x0 + c1 * y0)
            if abs(cu) <= 1e-15 * nn:
                if slack < -tol:
                    tmin, tmax = math.inf, -math.inf  # parallel and outside: no edge
                    break
            elif cu > 0.0:
                tmax = min(tmax, (slack + tol) / cu)
            else:
                tmin = max(tmin, (slack + tol) / cu)
        if tmin > tmax:
            continue
        tt = min(max(0.0, tmin), tmax)
        x, y = x0 + tt * u0, y0 + tt * u1
        # A sum of products, as before the far clamp: the same rounding, so the same
        # choice between near-tied candidates; the clamp above keeps it finite (``*``
        # never raises, unlike ``**``).
        dx, dy = x - px, y - py
        dd = dx * dx + dy * dy
        if dd < best_d:
            best, best_d = (x, y), dd
    return best
