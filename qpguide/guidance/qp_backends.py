"""Solvers of the two-level lexicographic QP behind ``"lexqp"``.

Decision variable: the body twist ``xi = [vx, vy, w]``. With ``Jn`` the wheel
Jacobian ``J`` with row ``j`` divided by ``qdot_max_j`` (so every wheel bound
reads ``|.| <= 1``), a box ``lo <= Jn xi <= hi`` that holds the wheel-speed
and, optionally, the wheel-acceleration limits, a desired twist ``d`` and a
partition ``(I1, I2)`` of the twist components into the high- and the
low-priority task::

    level 1:  t1* = argmin ||xi[I1] - d[I1]||^2        s.t.  lo <= Jn xi <= hi
    level 2:  z*  = argmin ||xi[I2] - d[I2]||^2        s.t.  lo <= Jn xi <= hi,
                                                             xi[I1] = t1*

Position priority: ``I1 = (vx, vy)``, ``I2 = (w,)``; heading priority the
reverse. The level-1 objective is strictly convex in ``xi[I1]``, so its
optimal task value ``t1*`` is unique and "keep level 1's optimum" is the
equality ``xi[I1] = t1*``. The backends that solve the levels one after the
other substitute it: level 2 has only the variables ``xi[I2]`` and the box
shifted by ``Jn[:, I1] t1*``. Before the substitution the level-1 solution
is moved into the box along the segment from an interior anchor point
(:func:`pull_into_box`), so level 2 is feasible by construction; the move is
of the order of the solver's feasibility tolerance (below ``1e-6`` of the
wheel limit with the settings here), and it is the only way level 2 can
degrade level 1.

Level 2 has one or two variables and is a Euclidean projection: of ``w_d``
onto an interval (position priority) or of ``R' v_d`` onto a polygon (heading
priority). It is solved exactly in closed form (:func:`clamp_to_interval`,
:func:`project_onto_polygon`) rather than by the QP solver. An iterative
solver is the wrong tool there: whenever level 1 spends a component of the
low-priority task to gain on its own (a yaw rate that frees wheel headroom
for the translation, or the reverse), the level-2 set shrinks to a point or
a segment, the multipliers stop being unique and ADMM stalls or, after a
warm start from a distant step, reports the problem infeasible. With OSQP on
level 2 this happened on 2 to 8 % of the steps of random-walk stress tests
on random robots; the closed forms have no such case. Level 1 (three
variables, a singular Hessian) is the QP, and goes to the solver.

Backends
--------
:class:`OsqpBackend`
    OSQP through its own API: the level-1 workspace is set up once; every
    step only updates ``q``, ``l``, ``u`` and warm-starts from the previous
    solution. The default.
:class:`QpsolversBackend`
    Any solver of ``qpsolvers``; level 1 is built and solved from scratch
    every step with :func:`qpsolvers.solve_problem`.
:class:`DaqpHierarchicalBackend`
    DAQP's native hierarchical mode (``break_points``): both levels in one
    call, each level written as soft equality constraints ``xi[I_k] = d[I_k]``
    whose squared violation DAQP minimises level by level.

Every backend raises :class:`~qpguide.errors.SolverError` when its solver does
not report an optimal solution; :mod:`qpguide.guidance.lexqp` then falls back
to the closed-form ``"exact"`` law for that step.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide.errors import SolverError

__all__ = [
    "EPS",
    "LexBackend",
    "SequentialBackend",
    "OsqpBackend",
    "QpsolversBackend",
    "DaqpHierarchicalBackend",
    "SolverFallbackWarning",
    "make_backend",
    "backend_names",
    "pull_into_box",
    "clamp_to_interval",
    "project_onto_polygon",
]

Array = NDArray[np.float64]

EPS = 1e-7
"""Absolute and relative tolerances of the iterative solvers.

In units of the wheel limit (the rows of ``Jn`` are normalised), so a
solution violates a wheel bound by at most about ``2 EPS`` of ``qdot_max_j``
before :func:`~qpguide.limits.project_to_bound` removes the rest.
"""

DEFAULT_SOLVER = "osqp"
DAQP_HIERARCHICAL = "daqp-hierarchical"
QPSOLVERS_PREFIX = "qpsolvers:"

_QPSOLVERS_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": EPS, "eps_rel": EPS, "polishing": False, "check_dualgap": False,
             "scaling": 0},
    # Without its duality-gap test ProxQP stops up to 1e-4 short of the optimum on
    # level 1 (its Hessian is singular: the free components have no cost).
    "proxqp": {"eps_abs": EPS, "eps_rel": 0.0, "check_duality_gap": True,
               "eps_duality_gap_abs": 1e-9, "eps_duality_gap_rel": 0.0},
    "clarabel": {"tol_feas": 1e-9, "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9},
    "daqp": {"primal_tol": 1e-9},
}
"""Tight tolerances for the ``qpsolvers`` backends whose setting names are known."""

_ITERATION_LIMIT_KEY = {"osqp": "max_iter", "proxqp": "max_iter", "clarabel": "max_iter",
                        "daqp": "iter_limit", "piqp": "max_iter", "scs": "max_iters",
                        "ecos": "max_iters", "cvxopt": "maxiters", "qpalm": "maxiter"}
"""Name of the iteration-limit setting of the ``qpsolvers`` backends that have one."""


class SolverFallbackWarning(RuntimeWarning):
    """A solver failed on some step and a fallback was used (counted in ``fallbacks``).

    ``"lexqp"`` falls back to the closed-form ``"exact"`` law; ``"mpc"`` first to
    its previous plan shifted by one step, then to ``"exact"``. Issued once per run.
    """


def pull_into_box(x: Array, anchor: Array, Jn: Array, lo: Array, hi: Array) -> Array:
    """Move ``x`` towards ``anchor`` until ``lo <= Jn x <= hi`` holds.

    Returns ``anchor + s (x - anchor)`` with the largest ``s`` in ``[0, 1]``
    that keeps every row in the box (a ratio test per wheel). ``anchor``
    must satisfy the box; ``x`` is returned unchanged if it already does.

    Parameters
    ----------
    x, anchor : (3,) arrays
        Twists [m/s, m/s, rad/s].
    Jn : (N, 3) array
        Normalised wheel Jacobian.
    lo, hi : (N,) arrays
        Box on ``Jn x`` [fraction of the wheel limit].
    """
    s = _pull_factor(Jn.tolist(), x.tolist(), anchor.tolist(), lo.tolist(), hi.tolist())
    if s >= 1.0:
        return x
    return anchor + s * (x - anchor)


def _pull_factor(rows: list[list[float]], x: list[float], anchor: list[float],
                 lo: list[float], hi: list[float]) -> float:
    """The ``s`` of :func:`pull_into_box` (plain floats: N <= 8 rows are faster so)."""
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


class LexBackend(ABC):
    """A solver of the two-level problem of the module docstring.

    Parameters
    ----------
    Jn : (N, 3) array
        Normalised wheel Jacobian.
    first : sequence of int
        ``I1``, the twist components of the high-priority task; the rest are ``I2``.
    max_iter : int, optional
        Iteration limit of the solver (its default when ``None``).
    """

    name: ClassVar[str] = ""

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None) -> None:
        self.Jn = np.array(Jn, dtype=float)
        self.first = tuple(int(i) for i in first)
        self.second = tuple(i for i in range(3) if i not in self.first)
        if not self.first or not self.second:
            raise ValueError(f"first: must be a proper subset of (0, 1, 2), got {first!r}")
        self.max_iter = max_iter
        self._rows = self.Jn.tolist()
        self._cols1 = [[row[i] for i in self.first] for row in self._rows]
        self._cols2 = [[row[i] for i in self.second] for row in self._rows]
        self._col2 = [c[0] for c in self._cols2]

    @abstractmethod
    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        """The lexicographic optimum ``xi`` (3,).

        Parameters
        ----------
        d : (3,) array
            Desired twist [m/s, m/s, rad/s].
        lo, hi : (N,) arrays
            Box on ``Jn xi``; must contain ``Jn anchor``.
        anchor : (3,) array
            A twist inside the box (used to make level 2 feasible).

        Raises
        ------
        SolverError
            If the solver does not report an optimal solution.
        """

    def _level2(self, x1: Array, lo: Array, hi: Array, anchor: Array
                ) -> tuple[list[float], list[float], list[float], list[float]]:
        """The level-1 solution moved into the box, its task value, and the level-2 box.

        Returns
        -------
        x1 : list of 3 floats
            Level-1 solution after :func:`pull_into_box` (feasible for level 2).
        t1 : list of float
            ``x1[I1]``, kept by level 2.
        lo2, hi2 : lists of N floats
            Box on ``Jn[:, I2] z``: the wheel box less the level-1 task's share.
        """
        xs, an = x1.tolist(), anchor.tolist()
        lo_, hi_ = lo.tolist(), hi.tolist()
        s = _pull_factor(self._rows, xs, an, lo_, hi_)
        if s < 1.0:
            xs = [a + s * (v - a) for v, a in zip(xs, an, strict=True)]
        t1 = [xs[i] for i in self.first]
        if len(t1) == 1:
            shifts = [c[0] * t1[0] for c in self._cols1]
        else:
            shifts = [c[0] * t1[0] + c[1] * t1[1] for c in self._cols1]
        lo2 = [lj - sj for lj, sj in zip(lo_, shifts, strict=True)]
        hi2 = [hj - sj for hj, sj in zip(hi_, shifts, strict=True)]
        return xs, t1, lo2, hi2

    def _assemble(self, t1: Sequence[float], z: Sequence[float]) -> Array:
        xi = [0.0, 0.0, 0.0]
        for i, v in zip(self.first, t1, strict=True):
            xi[i] = v
        for i, v in zip(self.second, z, strict=True):
            xi[i] = v
        return np.array(xi)


def _check_max_iter(max_iter: int | None) -> None:
    if max_iter is not None and (isinstance(max_iter, bool) or not isinstance(max_iter, int)
                                 or max_iter < 1):
        raise ValueError(f"max_iter: must be an integer >= 1 or None, got {max_iter!r}")


def clamp_to_interval(a: Sequence[float], lo: Sequence[float], hi: Sequence[float],
                      target: float, feasible: float) -> float:
    """Exact solution of ``min (z - target)^2  s.t.  lo <= a z <= hi`` (one variable).

    The constraints leave the interval ``[max_j l_j, min_j u_j]`` with ``l_j, u_j``
    the row bounds divided by ``a_j`` (swapped for ``a_j < 0``); the minimiser is
    ``target`` clamped to it. ``feasible`` is a point known to satisfy the
    constraints; it is returned if rounding empties the interval.
    """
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

    If ``p`` is outside, the closest point ``v*`` lies on the boundary, and
    ``p - v*`` is in the cone of the outward normals of the lines active at
    ``v*``, so ``p`` violates at least one of them, say line ``i``; ``v*`` is
    then also the point of the polygon's edge on line ``i`` closest to ``p``.
    For each violated line the edge is the segment of the line that the
    other constraints leave (a one-dimensional clamp), and its point closest
    to ``p`` is the foot of ``p`` clamped to it; the solution is the closest
    of these points. ``feasible`` is a point known to satisfy the
    constraints; it is returned if rounding leaves every edge empty.

    Parameters
    ----------
    A : (N, 2) sequence
    lo, hi : (N,) sequences
    p, feasible : (2,) sequences
    tol : float
        Feasibility tolerance, in the units of ``A v``.
    """
    px, py = p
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
        dd = (x - px) ** 2 + (y - py) ** 2
        if dd < best_d:
            best, best_d = (x, y), dd
    return best


class SequentialBackend(LexBackend):
    """A backend that solves level 1 with a QP solver, then level 2 in closed form.

    Level 2, after substitution of the level-1 task value, is the projection
    of the low-priority desired velocity onto an interval (one variable,
    :func:`clamp_to_interval`) or a polygon (two variables,
    :func:`project_onto_polygon`); see the module docstring for why.
    """

    @abstractmethod
    def _level1(self, d: Array, lo: Array, hi: Array) -> Array:
        """Level-1 solution ``xi`` (3,)."""

    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        x1, t1, lo2, hi2 = self._level2(self._level1(d, lo, hi), lo, hi, anchor)
        second = self.second
        z: Sequence[float]
        if len(second) == 1:
            i = second[0]
            z = (clamp_to_interval(self._col2, lo2, hi2, float(d[i]), x1[i]),)
        else:
            z = project_onto_polygon(self._cols2, lo2, hi2, d[list(second)].tolist(),
                                     [x1[i] for i in second])
        return self._assemble(t1, z)


class _OsqpWorkspace:
    """One OSQP problem, set up once; :meth:`solve` updates ``q, l, u`` and solves.

    osqp 1.x's ``OSQP.solve`` copies every field of the solver info into a new
    namespace and ``OSQP.update`` looks up constants and derivative caches on
    every call; at three variables that costs more than the solve itself
    (about 36 against 14 us per step here). The workspace therefore calls the
    solver object behind the public interface (``OSQP._solver``, OSQP's
    pybind11 ``OSQPSolver``: ``update_data_vec``, ``solve``, ``info``,
    ``solution``) when it is there, and the public methods otherwise.
    """

    def __init__(self, P: sp.csc_matrix, A: sp.csc_matrix, settings: dict[str, Any]) -> None:
        import osqp

        n, m = P.shape[0], A.shape[0]
        self._osqp = osqp.OSQP()
        self._osqp.setup(P, np.zeros(n), A, -np.ones(m), np.ones(m), **settings)
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        ext = getattr(self._osqp, "_solver", None)
        fast = all(hasattr(ext, a) for a in ("update_data_vec", "solve", "info", "solution"))
        self._ext = ext if fast else None

    def solve(self, q: Array, lo: Array, hi: Array) -> tuple[Array | None, str, int]:
        """``(x, status, iterations)``; ``x`` is None unless OSQP reports "solved"."""
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(q=q, l=lo, u=hi)
            ext.solve()
            info = ext.info
            if int(info.status_val) != self._solved:
                return None, str(info.status), int(info.iter)
            return np.array(ext.solution.x), "solved", int(info.iter)
        self._osqp.update(q=q, l=lo, u=hi)
        r = self._osqp.solve(raise_error=False)
        if int(r.info.status_val) != self._solved:
            return None, str(r.info.status), int(r.info.iter)
        return np.array(r.x), "solved", int(r.info.iter)


class OsqpBackend(SequentialBackend):
    """OSQP's own API for level 1: one workspace, set up once and warm-started.

    ``P = diag(1 on I1, 0 on I2)``, ``A = Jn``. The matrices never change, so
    no step refactorises a KKT system: each step calls ``update(q, l, u)``
    and ``solve``, warm-started from the previous solution. Settings, each
    for a reason found on this problem:

    - ``eps_abs = eps_rel =`` :data:`EPS`, termination checked every 5
      iterations;
    - ``scaling = 0``: the rows of ``Jn`` are already normalised by the wheel
      limits, and with Ruiz equilibration computed at set-up (where ``q = 0``)
      the adaptive ``rho`` of OSQP 1.1 can collapse to its floor (1e-6) on
      the first large ``q`` and never recover (iteration limit);
    - ``adaptive_rho_interval = 25``: a fixed interval (not one derived from
      timings) keeps runs reproducible;
    - infeasibility tests at ``1e-9`` instead of ``1e-4``: the problem is
      feasible (the anchor twist is) and bounded (``rank J = 3``) by
      construction, so a certificate can only be a false alarm, which the
      default tolerance raises on nearly degenerate boxes;
    - no duality-gap test (``check_dualgap``, new in OSQP 1.x): at
      degenerate optima the multipliers are not unique and can grow without
      bound, so the gap test can fail although the primal and dual residuals
      meet the tolerances;
    - no polishing (OSQP 1.x prints to stdout when it polishes).
    """

    name = "osqp"

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None) -> None:
        super().__init__(Jn, first, max_iter)
        settings: dict[str, Any] = {
            "eps_abs": EPS, "eps_rel": EPS, "polishing": False, "check_dualgap": False,
            "scaling": 0, "adaptive_rho_interval": 25, "check_termination": 5,
            "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9, "verbose": False, "warm_starting": True,
        }
        if max_iter is not None:
            settings["max_iter"] = max_iter
        mask = np.zeros(3)
        mask[list(self.first)] = 1.0
        self._mask1 = mask
        self._l1 = _OsqpWorkspace(sp.csc_matrix(np.diag(mask)), sp.csc_matrix(self.Jn), settings)
        self.settings = settings

    def _level1(self, d: Array, lo: Array, hi: Array) -> Array:
        x, status, iters = self._l1.solve(-self._mask1 * d, lo, hi)
        if x is None:
            raise SolverError(f"OSQP level 1: {status} after {iters} iterations",
                              status=status, problem=("level 1", d, lo, hi))
        return x


class QpsolversBackend(SequentialBackend):
    """Any ``qpsolvers`` backend; level 1 is built and solved from scratch every step.

    The same problem as :class:`OsqpBackend`, as ``G xi <= h`` with
    ``G = [Jn; -Jn]`` and ``h = [hi; -lo]``. Tight tolerances are passed to the
    solvers whose setting names are known (:data:`_QPSOLVERS_SETTINGS`).
    ``qpsolvers`` rebuilds the solver's matrices on every call: this backend
    is the reference that the set-up-once :class:`OsqpBackend` is compared with.

    Parameters
    ----------
    solver : str
        A name from ``qpsolvers.available_solvers``.
    """

    name = "qpsolvers"

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None,
                 solver: str = "osqp") -> None:
        super().__init__(Jn, first, max_iter)
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"solver: qpsolvers backend {solver!r} is not installed; installed: "
                f"{', '.join(qpsolvers.available_solvers)} (install more with "
                f"`pip install qpsolvers[{solver}]`)"
            )
        self.solver = solver
        self._kwargs = dict(_QPSOLVERS_SETTINGS.get(solver, {}))
        if max_iter is not None:
            key = _ITERATION_LIMIT_KEY.get(solver)
            if key is None:
                raise ValueError(f"max_iter: not supported for qpsolvers backend {solver!r}; "
                                 f"supported for {', '.join(sorted(_ITERATION_LIMIT_KEY))}")
            self._kwargs[key] = max_iter
        mask = np.zeros(3)
        mask[list(self.first)] = 1.0
        self._P1 = np.diag(mask)
        self._mask1 = mask
        self._G1 = np.vstack([self.Jn, -self.Jn])
        self._solve_problem = qpsolvers.solve_problem
        self._problem = qpsolvers.Problem

    def _solve(self, label: str, P: Array, q: Array, G: Array, h: Array) -> Array:
        problem = self._problem(P, q, G, h)
        with warnings.catch_warnings():
            # qpsolvers warns on failure itself; lexqp issues one warning per run instead.
            warnings.simplefilter("ignore")
            try:
                sol = self._solve_problem(problem, solver=self.solver, **self._kwargs)
            except Exception as exc:  # a backend may raise instead of reporting failure
                raise SolverError(f"qpsolvers/{self.solver} {label}: {exc}", status=repr(exc),
                                  problem=problem) from exc
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            raise SolverError(f"qpsolvers/{self.solver} {label}: no solution found",
                              status="not found", problem=problem)
        return np.asarray(sol.x, dtype=float)

    def _level1(self, d: Array, lo: Array, hi: Array) -> Array:
        return self._solve("level 1", self._P1, -self._mask1 * d, self._G1,
                           np.concatenate([hi, -lo]))


class DaqpHierarchicalBackend(LexBackend):
    """DAQP's hierarchical mode: both levels in one call of a persistent ``daqp.Model``.

    Constraint rows, in priority order: the wheel box ``lo <= Jn xi <= hi``
    (level 0), ``xi[I1] = d[I1]`` (level 1), ``xi[I2] = d[I2]`` (level 2);
    ``break_points`` end each level. DAQP minimises the squared violation of
    each level's rows while keeping the violations of the levels above it,
    which is the problem of the module docstring (the level-1 task value is
    kept by fixing its slacks). ``H = I`` only regularises directions no
    level determines; there are none, since ``I1`` and ``I2`` cover the twist.
    """

    name = DAQP_HIERARCHICAL

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None) -> None:
        super().__init__(Jn, first, max_iter)
        import daqp

        n = self.Jn.shape[0]
        self._n = n
        rows = np.eye(3)
        A = np.vstack([self.Jn, rows[list(self.first)], rows[list(self.second)]])
        self._bu = np.concatenate([np.ones(n), np.zeros(3)])
        self._bl = np.concatenate([-np.ones(n), np.zeros(3)])
        self._order = np.array(list(self.first) + list(self.second))
        sense = np.zeros(n + 3, dtype=np.intc)
        breaks = np.array([n, n + len(self.first), n + 3], dtype=np.intc)
        self._model = daqp.Model()
        # Primal tolerance 1e-8 of the wheel limit (DAQP's default is 1e-6). 1e-9 makes
        # DAQP 0.11 stop with exit flag 3 when every wheel of a 4-wheel robot saturates (a
        # degenerate active set); the command is projected onto the bound afterwards anyway.
        self._model.settings = {"primal_tol": 1e-8}
        if max_iter is not None:
            self._model.settings = {"iter_limit": max_iter}
        flag, _ = self._model.setup(np.eye(3), np.zeros(3), A, self._bu, self._bl, sense, breaks)
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}", status=str(flag),
                              problem=A)
        self._args: tuple[Any, ...] = (A, sense, breaks)

    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        n = self._n
        target = d[self._order]
        self._bu[:n] = hi
        self._bl[:n] = lo
        self._bu[n:] = target
        self._bl[n:] = target
        self._model.update(bupper=self._bu, blower=self._bl)
        x, _, flag, info = self._model.solve()
        # 1: optimal; 2: optimal with soft (here: task) constraints violated. Anything
        # else is a failure, including positive flags: an iteration limit hit inside the
        # hierarchy returns 3 with x = 0 (DAQP 0.11).
        if flag not in (1, 2) or not math.isfinite(sum(x.tolist())):
            raise SolverError(f"DAQP hierarchical: exit flag {flag} after "
                              f"{info.get('iterations', '?')} iterations", status=str(flag),
                              problem=(self._args, self._bu.copy(), self._bl.copy()))
        return np.array(x, dtype=float)


def backend_names() -> tuple[str, ...]:
    """Accepted values of the ``solver`` option of ``"lexqp"`` on this installation."""
    import qpsolvers

    names = [DEFAULT_SOLVER]
    try:
        import daqp  # noqa: F401
        names.append(DAQP_HIERARCHICAL)
    except ImportError:
        pass
    names += [QPSOLVERS_PREFIX + s for s in qpsolvers.available_solvers]
    names += [s for s in qpsolvers.available_solvers if s != DEFAULT_SOLVER]
    return tuple(names)


def make_backend(solver: str, Jn: Array, first: Sequence[int],
                 max_iter: int | None = None) -> LexBackend:
    """The backend named by ``solver``.

    Parameters
    ----------
    solver : str
        ``"osqp"``: OSQP's own API, set up once, warm-started.
        ``"daqp-hierarchical"``: DAQP's hierarchical mode. ``"qpsolvers:NAME"``:
        ``qpsolvers`` backend ``NAME`` from scratch each step (so
        ``"qpsolvers:osqp"`` is OSQP re-built every step); a bare ``NAME``
        other than ``"osqp"`` means the same.
    Jn, first, max_iter
        See :class:`LexBackend`.
    """
    _check_max_iter(max_iter)
    if not isinstance(solver, str):
        raise ValueError(f"solver: must be a string, got {solver!r}")
    if solver == DEFAULT_SOLVER:
        return OsqpBackend(Jn, first, max_iter)
    if solver == DAQP_HIERARCHICAL:
        try:
            return DaqpHierarchicalBackend(Jn, first, max_iter)
        except ImportError:
            raise ValueError("solver: 'daqp-hierarchical' needs DAQP; install it with "
                             "`pip install daqp`") from None
    name = solver[len(QPSOLVERS_PREFIX):] if solver.startswith(QPSOLVERS_PREFIX) else solver
    import qpsolvers

    if name not in qpsolvers.available_solvers:
        raise ValueError(
            f"solver: unknown value {solver!r}; use one of {', '.join(backend_names())} "
            f"(other qpsolvers backends: `pip install qpsolvers[{name}]`)"
        )
    return QpsolversBackend(Jn, first, max_iter, solver=name)
