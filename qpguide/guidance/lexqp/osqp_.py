"""OSQP through its own API: the level-1 workspace is set up once and warm-started."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpguide.errors import OptionError, SolverError
from qpguide.guidance.lexqp.backend import EPS, SequentialBackend
from qpguide.limits import solver_bounds

__all__ = ["OsqpBackend", "OsqpWorkspace"]

Array = NDArray[np.float64]


class OsqpWorkspace:
    """One OSQP problem, set up once; :meth:`solve` updates ``q, l, u`` and solves.

    osqp 1.x's public ``solve`` and ``update`` cost more than a three-variable solve,
    so the workspace calls the solver object behind them (``OSQP._solver``) if present.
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
        """``(x, status, iterations)``; ``x`` is None unless OSQP reports "solved" with a
        finite ``x`` (an exception of OSQP's is a failure too, named by the status)."""
        try:
            x, status, iters = self._solve(q, lo, hi)
        except Exception as exc:  # the backend boundary: nothing of OSQP's own escapes
            return None, f"{type(exc).__name__}: {exc}", 0
        if x is not None and not np.all(np.isfinite(x)):
            return None, "solved, but the solution is not finite", iters
        return x, status, iters

    def _solve(self, q: Array, lo: Array, hi: Array) -> tuple[Array | None, str, int]:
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
    """OSQP's own API for level 1: ``P = diag(1 on I1, 0 on I2)``, ``A = Jn`` set up once;
    each step updates ``q, l, u`` and solves, warm-started.

    Settings: ``scaling = 0`` (the rows are normalised already; with Ruiz
    equilibration at set-up OSQP 1.1's adaptive ``rho`` can collapse on the first
    large ``q``); a fixed ``adaptive_rho_interval`` (reproducible runs);
    infeasibility tests at ``1e-9`` (the problem is feasible and bounded by
    construction, so a certificate is a false alarm); no duality-gap test (the
    multipliers of degenerate optima are unbounded); no polishing (it prints).
    """

    name = "osqp"

    def __init__(self, Jn: Array, first: Sequence[int], max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> None:
        super().__init__(Jn, first, max_iter, solver_options)
        settings: dict[str, Any] = {
            "eps_abs": EPS, "eps_rel": EPS, "polishing": False, "check_dualgap": False,
            "scaling": 0, "adaptive_rho_interval": 25, "check_termination": 5,
            "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9, "verbose": False, "warm_starting": True,
        }
        if max_iter is not None:
            settings["max_iter"] = max_iter
        settings.update(self.solver_options)
        try:
            self.level1_workspace = OsqpWorkspace(sp.csc_matrix(np.diag(self._mask1)),
                                                  sp.csc_matrix(self.Jn), settings)
        except (TypeError, ValueError) as exc:
            raise OptionError(f"solver_options: OSQP refused its settings {settings}: {exc}"
                              ) from None
        """The level-1 OSQP problem (the benchmark times its solves alone)."""
        self.settings = settings

    def level1(self, d: Array, lo: Array, hi: Array) -> Array:
        x, status, iters = self.level1_workspace.solve(-self._mask1 * d, *solver_bounds(lo, hi))
        if x is None:
            raise SolverError(f"OSQP level 1: {status} after {iters} iterations",
                              status=status, problem=("level 1", d, lo, hi))
        return x
