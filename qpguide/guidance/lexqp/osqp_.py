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

    osqp 1.x's public ``solve`` and ``update`` cost more than the solve itself at
    three variables, so the workspace calls the solver object behind them
    (``OSQP._solver``, OSQP's pybind11 ``OSQPSolver``) when it is there, and the
    public methods otherwise.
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
        """``(x, status, iterations)``; ``x`` is None unless OSQP reports "solved".

        An exception of OSQP itself (``OSQPException`` on data it cannot take)
        and a "solved" ``x`` that is not finite are failures too (``x`` None,
        the status says which), so the caller's fallback counts them.
        """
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
    """OSQP's own API for level 1: one workspace, set up once and warm-started.

    ``P = diag(1 on I1, 0 on I2)``, ``A = Jn``: the matrices never change, so each
    step only updates ``q, l, u`` and solves, warm-started. Settings:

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
        mask = np.zeros(3)
        mask[list(self.first)] = 1.0
        self._mask1 = mask
        try:
            self.level1_workspace = OsqpWorkspace(sp.csc_matrix(np.diag(mask)),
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
