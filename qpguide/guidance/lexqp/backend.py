"""The two-level problem behind ``"lexqp"`` and the base classes of its solvers.

With ``Jn`` the wheel Jacobian with row ``j`` divided by ``qdot_max_j``, a box
``lo <= Jn xi <= hi`` holding the speed (and optionally acceleration) limits, a
desired twist ``d`` and the twist components ``I1`` of the high-priority task
(``I2`` the rest; position priority ``I1 = (vx, vy)``)::

    level 1:  t1* = argmin ||xi[I1] - d[I1]||^2        s.t.  lo <= Jn xi <= hi
    level 2:  z*  = argmin ||xi[I2] - d[I2]||^2        s.t.  lo <= Jn xi <= hi,
                                                             xi[I1] = t1*

``t1*`` is unique (the objective is strictly convex in ``xi[I1]``), so level 2
substitutes it. The level-1 solution is first pulled into the box along the
segment from an interior anchor (:func:`~.geometry.pull_factor`, a move of the
order of the solver's tolerance), so level 2 is feasible by construction. Level
2, a projection onto an interval or a polygon, is solved exactly in closed form
(:mod:`.geometry`): when level 1 spends a low-priority component its set
degenerates and an iterative solver stalls.

Decoupled (``decoupled=True``): each level moves only its own components, the
others held at what the level above chose (on level 1 at ``anchor[I2]``); both
levels are then closed-form projections (:meth:`LexBackend.solve_decoupled`).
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
"""Absolute and relative tolerances of the iterative solvers [fraction of the wheel limit]."""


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

    @abstractmethod
    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        """The lexicographic optimum ``xi`` (3,).

        Parameters
        ----------
        d : (3,) array
            Desired twist [m/s, m/s, rad/s].
        lo, hi : (N,) arrays
            Box on ``Jn xi``.
        anchor : (3,) array
            A twist whose ``Jn anchor`` lies in the box.

        Raises
        ------
        SolverError
            If the solver does not report an optimal solution.
        """

    def _level2(self, x1: Array, lo: Array, hi: Array, anchor: Array
                ) -> tuple[list[float], list[float], list[float], list[float]]:
        """``(x1, t1, lo2, hi2)``: the level-1 solution pulled into the box, its task
        value ``x1[I1]``, and the box on ``Jn[:, I2] z`` that level 2 keeps."""
        xs, an = x1.tolist(), anchor.tolist()
        lo_, hi_ = lo.tolist(), hi.tolist()
        s = pull_factor(self._rows, xs, an, lo_, hi_)
        if s < 1.0:
            xs = [a + s * (v - a) for v, a in zip(xs, an, strict=True)]
        t1 = [xs[i] for i in self.first]
        return (xs, t1, *_shifted_box(lo_, hi_, self._cols1, t1))

    def solve_decoupled(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        """The optimum ``xi`` (3,) of the decoupled problem, exactly, level by level
        (parameters as for :meth:`solve`)."""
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
    """``argmin |z - target|^2  s.t.  lo <= A z <= hi`` (rows ``cols``), one or two variables;
    ``feasible`` if rounding empties the set."""
    if len(target) == 1:
        return [clamp_to_interval([c[0] for c in cols], lo, hi, target[0], feasible[0])]
    return list(project_onto_polygon(cols, lo, hi, target, feasible))


def check_max_iter(max_iter: int | None) -> int | None:
    """Validate the ``max_iter`` option: ``None`` or an integer >= 1 (``50.0`` too), as an
    ``int``; else :class:`~qpguide.errors.OptionError`."""
    if max_iter is None:
        return None
    return validate.integer("max_iter", max_iter, minimum=1,
                            fix="the iteration limit of the solver, a whole number")


class SequentialBackend(LexBackend):
    """A backend that solves level 1 with a QP solver, then level 2 in closed form."""

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> None:
        super().__init__(Jn, first, max_iter, solver_options)
        self._mask1 = np.zeros(3)
        self._mask1[list(self.first)] = 1.0

    @abstractmethod
    def level1(self, d: Array, lo: Array, hi: Array) -> Array:
        """Level-1 solution ``xi`` (3,)."""

    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        x1, t1, lo2, hi2 = self._level2(self.level1(d, lo, hi), lo, hi, anchor)
        second = self.second
        z = _project(self._cols2, lo2, hi2, [float(d[i]) for i in second],
                     [x1[i] for i in second])
        return self._assemble(t1, z)
