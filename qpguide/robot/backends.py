"""Two backends for one set of equations: numpy (reference) and CasADi (generated code).

The motor and rigid-body equations of :mod:`qpguide.robot.motor` and
:mod:`qpguide.robot.dynamics` are written once against the interface below:
:data:`NUMPY` evaluates them to numbers, :data:`CASADI` to symbolic expressions.

Both backends propagate NaN through :meth:`Ops.clip` (CasADi's ``fmin`` and
``fmax`` return the other argument for a NaN, which would turn a NaN voltage
into a silent ``-Vmax``); ``inf`` is clipped to the bound in both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["Ops", "CasadiOps", "NUMPY", "CASADI"]


class Ops:
    """The numpy backend; :class:`CasadiOps` overrides each operation."""

    name = "numpy"

    def const(self, a: Any) -> Any:
        """A constant array (column vector for 1-D input)."""
        return np.asarray(a, dtype=float)

    def mtimes(self, A: Any, x: Any) -> Any:
        return A @ x

    def vcat(self, parts: list[Any]) -> Any:
        return np.concatenate([np.atleast_1d(p) for p in parts])

    def clip(self, x: Any, lo: Any, hi: Any) -> Any:
        """``x`` limited to ``[lo, hi]``; NaN stays NaN."""
        return np.minimum(np.maximum(x, lo), hi)

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        """``a`` where ``cond`` holds, else ``b`` (elementwise)."""
        return np.where(cond, a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return np.maximum(a, b)

    def fabs(self, x: Any) -> Any:
        return np.abs(x)

    def tanh(self, x: Any) -> Any:
        return np.tanh(x)

    def sin(self, x: Any) -> Any:
        return np.sin(x)

    def cos(self, x: Any) -> Any:
        return np.cos(x)


class CasadiOps(Ops):
    """The CasADi backend: every operation builds a symbolic expression."""

    name = "casadi"

    def __init__(self) -> None:
        import casadi

        self.ca = casadi

    def const(self, a: Any) -> Any:
        return self.ca.DM(np.asarray(a, dtype=float))

    def mtimes(self, A: Any, x: Any) -> Any:
        return self.ca.mtimes(A, x)

    def vcat(self, parts: list[Any]) -> Any:
        return self.ca.vertcat(*parts)

    def clip(self, x: Any, lo: Any, hi: Any) -> Any:
        # Comparisons, not fmin/fmax: a NaN fails both tests and passes through.
        if_else = self.ca.if_else
        return if_else(x < lo, lo, if_else(x > hi, hi, x))

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        return self.ca.if_else(cond, a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return self.ca.fmax(a, b)

    def fabs(self, x: Any) -> Any:
        return self.ca.fabs(x)

    def tanh(self, x: Any) -> Any:
        return self.ca.tanh(x)

    def sin(self, x: Any) -> Any:
        return self.ca.sin(x)

    def cos(self, x: Any) -> Any:
        return self.ca.cos(x)


NUMPY = Ops()
"""Evaluate with numpy."""


class _LazyCasadi:
    """Import CasADi on first use only."""

    _ops: CasadiOps | None = None

    def get(self) -> CasadiOps:
        """The backend (CasADi is imported on the first call)."""
        if self._ops is None:
            self._ops = CasadiOps()
        return self._ops


CASADI = _LazyCasadi()
"""``CASADI.get()`` is the CasADi backend."""
