"""One OSQP problem of the LTV MPC and the state that belongs to it between steps."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import osqp
from numpy.typing import NDArray

from qpguide.guidance.mpc.ltv.patterns import QPPatterns

__all__ = ["QPWorkspace"]

Array = NDArray[np.float64]
Index = NDArray[Any]


class QPWorkspace:
    """An OSQP problem set up once on the fixed patterns, and its warm-start state (one per
    weighted MPC, two per lexicographic MPC).

    ``multipliers``: the last solution's dynamics multipliers (the curvature's
    ``lambda``); ``active``: its active set (the shortcut's guess); ``pending``,
    ``warm``: the constraint data and warm start queued for the next OSQP solve
    (a step the shortcut answers does not touch OSQP).
    """

    def __init__(self, patterns: QPPatterns, settings: dict[str, Any], P_values: Array) -> None:
        qp = osqp.OSQP()
        P = patterns.P_pattern.copy()
        P.data = P_values
        A = patterns.A_pattern.copy()
        A.data = np.ones_like(A.data)
        m = A.shape[0]
        qp.setup(P, np.zeros(patterns.problem.n_z), A, -np.ones(m), np.ones(m), **settings)
        self.osqp = qp
        self.multipliers: Array | None = None
        self.active: tuple[Index, Index] | None = None
        self.pending: tuple[Array, Array, Array] | None = None
        self.warm: tuple[Array, Array | None] | None = None

    def warm_start(self, x: Array, y: Array | None = None) -> None:
        """Queue OSQP's warm start for the next solve: ``x``, and ``y`` if given (else the last
        ``y`` given, or OSQP's own duals)."""
        y_prev = None if self.warm is None else self.warm[1]
        self.warm = (x, y if y is not None else y_prev)

    def solve(self, q: Array, Pv: Array | None, time_left: Callable[[], float | None]) -> Any:
        """One OSQP solve on the queued data and ``Pv`` (new values of ``P``, or None); ``None``
        if ``time_left()`` [s, None: no budget], asked after the data update, is not positive."""
        if self.warm is not None:
            x, y = self.warm
            self.warm = None
            if y is None:
                self.osqp.warm_start(x=x)
            else:
                self.osqp.warm_start(x=x, y=y)
        data: dict[str, Array] = {"q": q}
        if Pv is not None:
            data["Px"] = Pv
        if self.pending is not None:  # one update, so OSQP factorises its KKT matrix once
            data["Ax"], data["l"], data["u"] = self.pending
            self.pending = None
        self.osqp.update(**data)
        left = time_left()
        if left is not None:
            if left <= 0:
                return None
            self.osqp.update_settings(time_limit=left)
        return self.osqp.solve(raise_error=False)
