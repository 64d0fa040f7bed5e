"""DAQP's hierarchical mode: both levels of the lexicographic QP in one call."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import SolverError
from qpguide.guidance.lexqp.backend import LexBackend
from qpguide.limits import solver_bounds

__all__ = ["DaqpHierarchicalBackend", "DAQP_HIERARCHICAL"]

Array = NDArray[np.float64]

DAQP_HIERARCHICAL = "daqp-hierarchical"
"""The ``solver`` name of this backend."""


class DaqpHierarchicalBackend(LexBackend):
    """DAQP's hierarchical mode: both levels in one call of a persistent ``daqp.Model``.

    Rows in priority order: the wheel box ``lo <= Jn xi <= hi``, ``xi[I1] = d[I1]``,
    ``xi[I2] = d[I2]``; DAQP minimises each level's squared violation keeping those
    of the levels above, the problem of :mod:`.backend`.
    """

    name = DAQP_HIERARCHICAL

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> None:
        super().__init__(Jn, first, max_iter, solver_options)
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
        if self.solver_options:
            self._model.settings = dict(self.solver_options)
        flag, _ = self._model.setup(np.eye(3), np.zeros(3), A, self._bu, self._bl, sense, breaks)
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}", status=str(flag),
                              problem=A)
        self._args: tuple[Any, ...] = (A, sense, breaks)

    def solve(self, d: Array, lo: Array, hi: Array, anchor: Array) -> Array:
        n = self._n
        target = d[self._order]
        self._bl[:n], self._bu[:n] = solver_bounds(lo, hi)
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
