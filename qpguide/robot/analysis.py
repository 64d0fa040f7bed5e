"""Lemma 1 analysis and the speed limits a wheel-speed bound implies.

The feasible twist set under ``|qdot_j| <= qdot_max_j`` is the polytope
``{xi : |J_j . xi| <= qdot_max_j for all j}``. At zero yaw rate its slice is a
centrally symmetric polygon in ``(vx, vy)``; the top speed in a body-frame
direction ``d`` is ``1 / max_j |Jl_j . d| / qdot_max_j``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Lemma1Analysis", "analyse", "top_speed", "translational_polygon", "C1_TOL", "RANK_TOL",
           "ORTHOGONALITY_TOL", "MAX_CONDITION", "NUMERIC_RANGE", "numeric_problems"]

C1_TOL = 1e-9
"""``|cos gamma_h|`` below this violates C.1."""
RANK_TOL = 1e-9
"""Singular values of ``M`` below ``RANK_TOL * sigma_max`` count as zero (C.2)."""
ORTHOGONALITY_TOL = 1e-9
"""``|P_span(Ml) Ma| / |Ma|`` below this counts as orthogonal."""
MAX_CONDITION = 1e8
"""A robot whose ``cond(J)`` exceeds this is refused as numerically singular: beyond it
``J+``, the QP solvers and the closed-form laws lose more than half of the digits."""
NUMERIC_RANGE = 1e100
"""Every row of ``J`` and of ``J / qdot_max`` must be finite with a norm in
``[1 / NUMERIC_RANGE, NUMERIC_RANGE]``, so that the laws' products neither overflow
nor underflow."""


@dataclass(frozen=True)
class Lemma1Analysis:
    """What Lemma 1 and the wheel limits say about one robot.

    Attributes
    ----------
    cos_gamma : tuple of float
        ``cos gamma_h`` per wheel; C.1 requires each to be non-zero.
    c1_ok : tuple of bool
        C.1 per wheel (``|cos gamma_h| > C1_TOL``).
    singular_values : tuple of float
        Singular values of ``M``, largest first.
    rank : int
        Numerical rank of ``M`` (relative tolerance ``RANK_TOL``).
    c2_ok : bool
        C.2: ``rank M = 3``.
    condition_number : float
        2-norm condition number of ``J`` (``inf`` when singular).
    ma_projection_M, ma_projection_J : float
        ``|P Ma| / |Ma|`` with ``P`` the orthogonal projector onto the span of
        the translational columns, for ``M`` (the paper's statement) and for
        ``J`` (what the wheel-speed tasks see; equal for identical wheels).
        Zero when ``Ma`` is orthogonal to ``span(Ml)``.
    ma_orthogonal : bool
        The controller's design assumption holds (docs/method.md section 2), on ``J``.
    top_speed_best : float
        Largest translational speed at zero yaw rate, best direction [m/s].
    best_direction : float
        Body-frame direction of ``top_speed_best`` [rad].
    top_speed_isotropic : float
        Largest speed reachable in every direction at zero yaw rate [m/s].
    worst_direction : float
        Body-frame direction where the top speed is smallest [rad].
    top_yaw_rate : float
        Largest yaw rate at zero translation [rad/s].
    """

    cos_gamma: tuple[float, ...]
    c1_ok: tuple[bool, ...]
    singular_values: tuple[float, ...]
    rank: int
    c2_ok: bool
    condition_number: float
    ma_projection_M: float
    ma_projection_J: float
    ma_orthogonal: bool
    top_speed_best: float
    best_direction: float
    top_speed_isotropic: float
    worst_direction: float
    top_yaw_rate: float
    numeric: tuple[str, ...] = ()
    """Why the numerics cannot handle the robot although Lemma 1 holds
    (:func:`numeric_problems`); empty when they can."""

    @property
    def singular(self) -> bool:
        """C.1 fails for some wheel, C.2 fails, or the robot is numerically singular."""
        return not (all(self.c1_ok) and self.c2_ok) or bool(self.numeric)

    @property
    def ill_conditioned(self) -> bool:
        """Lemma 1 holds but the numerics cannot handle the robot (:attr:`numeric`)."""
        return bool(self.numeric)

    def problems(self) -> list[str]:
        """Human-readable list of Lemma 1 violations (empty when regular)."""
        out = [
            f"wheel[{h}]: C.1 violated, cos(gamma) = {c:.3g} (a conventional wheel has no "
            "extra mobility; use |gamma| < 90 deg)"
            for h, (c, ok) in enumerate(zip(self.cos_gamma, self.c1_ok, strict=True))
            if not ok
        ]
        if not self.c2_ok:
            sv = ", ".join(f"{s:.3g}" for s in self.singular_values)
            out.append(
                f"C.2 violated: rank(M) = {self.rank} < 3 (singular values {sv}); some twists "
                "produce zero wheel speed. Move the wheels or turn the hub axes so that they "
                "are not all parallel and their lines do not all meet in one point"
            )
        out.extend(self.numeric)
        return out


def top_speed(
    Jl: NDArray[np.float64], qdot_max: NDArray[np.float64], direction: float | NDArray[np.float64]
) -> NDArray[np.float64]:
    """Top translational speed at zero yaw rate in body-frame ``direction`` [m/s].

    Parameters
    ----------
    Jl : (N, 2) array
        Translational columns of ``J``.
    qdot_max : (N,) array
        Wheel speed limits [rad/s].
    direction : float or array
        Body-frame direction(s) of travel [rad].
    """
    d = np.atleast_1d(np.asarray(direction, dtype=float))
    A = Jl / qdot_max[:, None]
    load = np.abs(A @ np.vstack([np.cos(d), np.sin(d)]))  # (N, len(d))
    with np.errstate(divide="ignore"):
        return 1.0 / load.max(axis=0)


def _best_direction(A: NDArray[np.float64]) -> float:
    """Direction minimising ``max_j |A_j . d|`` over unit ``d``, exactly.

    The minimum of a maximum of ``|linear|`` functions on the circle lies where
    two of them are equal (``d`` orthogonal to ``A_i -+ A_k``) or where one
    vanishes; evaluating all those candidates is exact, unlike a grid.
    """
    cands: list[NDArray[np.float64]] = []
    n = A.shape[0]
    for i in range(n):
        cands.append(A[i])
        for k in range(i + 1, n):
            cands.append(A[i] - A[k])
            cands.append(A[i] + A[k])
    best_val, best_dir = math.inf, 0.0
    for c in cands:
        nc = math.hypot(c[0], c[1])
        if nc < 1e-15:
            continue
        d = np.array([-c[1], c[0]]) / nc  # orthogonal to c
        val = float(np.max(np.abs(A @ d)))
        if val < best_val - 1e-15:
            best_val, best_dir = val, math.atan2(d[1], d[0])
    return best_dir


def translational_polygon(
    Jl: NDArray[np.float64], qdot_max: NDArray[np.float64], n: int = 720
) -> NDArray[np.float64]:
    """Boundary of the feasible velocity set at zero yaw rate, ``(n, 2)`` [m/s].

    Sampled in body-frame direction: point ``k`` is ``top_speed(theta_k) d_k``.
    """
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    v = top_speed(Jl, qdot_max, th)
    return np.column_stack([v * np.cos(th), v * np.sin(th)])


def _projection_ratio(T: NDArray[np.float64], a: NDArray[np.float64]) -> float:
    na = float(np.linalg.norm(a))
    if na == 0.0 or not np.all(np.isfinite(T)) or not np.all(np.isfinite(a)):
        return math.nan
    coef, *_ = np.linalg.lstsq(T, a, rcond=None)
    return float(np.linalg.norm(T @ coef)) / na


def numeric_problems(J: NDArray[np.float64], qdot_max: NDArray[np.float64]) -> list[str]:
    """Why ``J`` and ``qdot_max`` are beyond what the numerics can handle (empty if not):
    :data:`NUMERIC_RANGE` and :data:`MAX_CONDITION`, checked before any SVD sees ``J``
    (one of a matrix holding ``inf`` may never return), each message naming the wheel
    or the figure, the threshold and what to change."""
    out: list[str] = []
    with np.errstate(all="ignore"):
        Jn = J / qdot_max[:, None]
        rows = np.linalg.norm(J, axis=1) if np.all(np.isfinite(J)) else None
        rows_n = np.linalg.norm(Jn, axis=1) if np.all(np.isfinite(Jn)) else None
    lo, hi = 1.0 / NUMERIC_RANGE, NUMERIC_RANGE
    for name, A, R, fix in (
            ("J", J, rows, "check the wheel radius [m] and the roller angle (|gamma| < 90 "
                           "deg, not within 1e-8 deg of it)"),
            ("J / qdot_max", Jn, rows_n, "check the wheel radius [m] and the speed limit "
                                         "qdot_max [rad/s]")):
        if R is None:
            bad = sorted({int(h) for h in np.flatnonzero(~np.all(np.isfinite(A), axis=1))})
            out.append(f"numerically singular: {name} has non-finite entries in row(s) "
                       f"{', '.join(f'wheel[{h}]' for h in bad)} (1 / (radius cos gamma) "
                       f"overflows); {fix}")
            return out
        bad = [h for h, v in enumerate(R) if not lo <= v <= hi]
        if bad:
            out.append(f"numerically singular: row norm(s) of {name} "
                       + ", ".join(f"wheel[{h}] {R[h]:.3g}" for h in bad)
                       + f" outside [{lo:.0e}, {hi:.0e}] (NUMERIC_RANGE): products of such "
                       f"numbers under- or overflow; {fix}")
            return out
    sv = np.linalg.svd(J, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not cond <= MAX_CONDITION:
        out.append(f"ill-conditioned: cond(J) = {cond:.3g} exceeds {MAX_CONDITION:.0e} "
                   "(MAX_CONDITION): the pseudo-inverse and the solvers would lose most "
                   "digits. Make the wheel radii and the roller angles less extreme "
                   "(|gamma| away from 90 deg, radii within a few decades of each other) "
                   "or move the wheels so that their rows of M are less nearly dependent")
    return out


def analyse(
    M: NDArray[np.float64],
    J: NDArray[np.float64],
    cos_gamma: NDArray[np.float64],
    qdot_max: NDArray[np.float64],
) -> Lemma1Analysis:
    """The Lemma 1 analysis and the speed limits of ``M`` (eq. 8), ``J`` (``qdot = J xi``),
    ``cos gamma_h`` and the wheel speed limits [rad/s] (one per wheel)."""
    c1 = tuple(bool(abs(c) > C1_TOL) for c in cos_gamma)
    sv = np.linalg.svd(M, compute_uv=False)
    rank = int(np.sum(sv > RANK_TOL * max(sv[0], 1e-300)))
    c2 = rank == 3
    regular = all(c1) and c2
    numeric: list[str] = numeric_problems(J, qdot_max) if regular else []
    regular = regular and not numeric
    if regular:
        svj = np.linalg.svd(J, compute_uv=False)
        cond = float(svj[0] / svj[-1])
        A = J[:, :2] / qdot_max[:, None]
        best = _best_direction(A)
        v_best = float(top_speed(J[:, :2], qdot_max, best)[0])
        norms = np.hypot(A[:, 0], A[:, 1])
        jw = int(np.argmax(norms))
        v_iso = float(1.0 / norms[jw])
        worst = math.atan2(A[jw, 1], A[jw, 0])
        w_top = float(1.0 / np.max(np.abs(J[:, 2]) / qdot_max))
    else:
        cond, v_best, best, v_iso, worst, w_top = (math.inf, math.nan, math.nan, math.nan,
                                                   math.nan, math.nan)
    pm = _projection_ratio(M[:, :2], M[:, 2])
    pj = _projection_ratio(J[:, :2], J[:, 2]) if regular else math.nan
    return Lemma1Analysis(
        cos_gamma=tuple(float(c) for c in cos_gamma),
        c1_ok=c1,
        singular_values=tuple(float(s) for s in sv),
        rank=rank,
        c2_ok=c2,
        condition_number=cond,
        ma_projection_M=pm,
        ma_projection_J=pj,
        ma_orthogonal=bool(pj < ORTHOGONALITY_TOL) if regular else False,
        top_speed_best=v_best,
        best_direction=best,
        top_speed_isotropic=v_iso,
        worst_direction=worst,
        top_yaw_rate=w_top,
        numeric=tuple(numeric),
    )
