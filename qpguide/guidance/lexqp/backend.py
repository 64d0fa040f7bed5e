"""The two-level problem behind ``"lexqp"`` and the base classes of its solvers.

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
(:func:`~.geometry.pull_into_box`), so level 2 is feasible by construction; the move is
of the order of the solver's feasibility tolerance (below ``1e-6`` of the
wheel limit with the settings here), and it is the only way level 2 can
degrade level 1.

Level 2 has one or two variables and is a Euclidean projection: of ``w_d``
onto an interval (position priority) or of ``R' v_d`` onto a polygon (heading
priority). It is solved exactly in closed form (:func:`~.geometry.clamp_to_interval`,
:func:`~.geometry.project_onto_polygon`): when level 1 spends a component of the
low-priority task, the level-2 set shrinks to a point or a segment, the multipliers
stop being unique and an iterative solver stalls. Level 1 (three variables, a
singular Hessian) goes to the QP solver.

Decoupled problem (the ``decoupled`` option of ``"lexqp"``). Each level may
move only its own task's components; the others are held: at the value the
level above chose, and, on level 1, at ``h = anchor[I2]`` (``0`` without
rate limits, the previous twist with them: the one twist known to meet
them)::

    level 1:  t1* = argmin ||t - d[I1]||^2   s.t.  lo <= Jn[:, I1] t + Jn[:, I2] h   <= hi
    level 2:  z*  = argmin ||z - d[I2]||^2   s.t.  lo <= Jn[:, I1] t1* + Jn[:, I2] z <= hi

and ``xi[I1] = t1*``, ``xi[I2] = z*``: both levels are projections onto an interval
or a polygon, solved by the same closed forms (:meth:`LexBackend.solve_decoupled`,
every backend); level 1's set contains ``anchor[I1]`` and level 2's ``h``.

The solvers, one per module: :mod:`.osqp_` (the default), :mod:`.qpsolvers_`,
:mod:`.daqp_`; :mod:`.solvers` parses the ``solver`` option.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from qpguide import validate
from qpguide.errors import OptionError
from qpguide.guidance.lexqp.geometry import clamp_to_interval, project_onto_polygon, pull_factor

__all__ = ["EPS", "LexBackend", "SequentialBackend", "check_max_iter"]

Array = NDArray[np.float64]

EPS = 1e-7
"""Absolute and relative tolerances of the iterative solvers, in units of the wheel limit:
a solution violates a bound by at most about ``2 EPS`` before
:func:`~qpguide.limits.project_to_bound`."""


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
    solver_options : dict, optional
        Settings passed to the solver, overriding the backend's own.
    """

    name: ClassVar[str] = ""

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> None:
        self.solver_options = dict(solver_options or {})
        self.Jn = np.array(Jn, dtype=float)
        self.first = tuple(int(i) for i in first)
        self.second = tuple(i for i in range(3) if i not in self.first)
        if not self.first or not self.second:
            raise OptionError(f"first: must be a proper subset of (0, 1, 2), got {first!r}")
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
        s = pull_factor(self._rows, xs, an, lo_, hi_)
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

    def solve_decoupled(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        """The optimum ``xi`` (3,) of the decoupled problem (module docstring), solved
        exactly level by level; no solver is called.

        Parameters
        ----------
        d, lo, hi, anchor
            As for :meth:`solve`; ``Jn anchor`` must lie in the box.
        """
        an = anchor.tolist()
        lo_, hi_ = lo.tolist(), hi.tolist()
        first, second = self.first, self.second
        held = [an[i] for i in second]
        lo1, hi1 = _shifted_box(lo_, hi_, self._cols2, held)
        t1 = _project(self._cols1, lo1, hi1, [float(d[i]) for i in first],
                      [an[i] for i in first])
        lo2, hi2 = _shifted_box(lo_, hi_, self._cols1, t1)
        z = _project(self._cols2, lo2, hi2, [float(d[i]) for i in second], held)
        return self._assemble(t1, z)

    def _assemble(self, t1: Sequence[float], z: Sequence[float]) -> Array:
        xi = [0.0, 0.0, 0.0]
        for i, v in zip(self.first, t1, strict=True):
            xi[i] = v
        for i, v in zip(self.second, z, strict=True):
            xi[i] = v
        return np.array(xi)


def _shifted_box(lo: list[float], hi: list[float], cols: list[list[float]],
                 held: Sequence[float]) -> tuple[list[float], list[float]]:
    """The box ``lo <= A z + C h <= hi`` as a box on ``A z``: ``lo - C h``, ``hi - C h``."""
    shifts = [sum(c * v for c, v in zip(row, held, strict=True)) for row in cols]
    return ([lj - sj for lj, sj in zip(lo, shifts, strict=True)],
            [hj - sj for hj, sj in zip(hi, shifts, strict=True)])


def _project(cols: list[list[float]], lo: list[float], hi: list[float],
             target: Sequence[float], feasible: Sequence[float]) -> list[float]:
    """``argmin |z - target|^2  s.t.  lo <= A z <= hi`` for one or two variables, exactly.

    ``A`` has the rows ``cols``; ``feasible`` is a point of the set, returned if
    rounding empties it.
    """
    if len(target) == 1:
        return [clamp_to_interval([c[0] for c in cols], lo, hi, target[0], feasible[0])]
    return list(project_onto_polygon(cols, lo, hi, target, feasible))


def check_max_iter(max_iter: int | None) -> int | None:
    """Validate the ``max_iter`` option: ``None`` or an integer >= 1 (``50.0`` too, as a
    TOML or JSON file may give it), returned as an ``int``.

    Raises
    ------
    OptionError
        Anything else, e.g. ``0``, ``50.5`` or ``True``.
    """
    if max_iter is None:
        return None
    return validate.integer("max_iter", max_iter, minimum=1,
                            fix="the iteration limit of the solver, a whole number")


class SequentialBackend(LexBackend):
    """A backend that solves level 1 with a QP solver, then level 2 in closed form
    (module docstring)."""

    @abstractmethod
    def level1(self, d: Array, lo: Array, hi: Array) -> Array:
        """Level-1 solution ``xi`` (3,)."""

    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        x1, t1, lo2, hi2 = self._level2(self.level1(d, lo, hi), lo, hi, anchor)
        second = self.second
        z: Sequence[float]
        if len(second) == 1:
            i = second[0]
            z = (clamp_to_interval(self._col2, lo2, hi2, float(d[i]), x1[i]),)
        else:
            z = project_onto_polygon(self._cols2, lo2, hi2, d[list(second)].tolist(),
                                     [x1[i] for i in second])
        return self._assemble(t1, z)
