"""Two backends for one set of equations: numpy (reference) and CasADi (generated code).

The motor and rigid-body equations of :mod:`qpguide.robot.motor` and
:mod:`qpguide.robot.dynamics` are written once against :class:`Ops`: :data:`NUMPY`
evaluates them to numbers, :func:`casadi_ops` to symbolic expressions.

Both backends propagate NaN through ``clip`` (CasADi's ``fmin`` and ``fmax`` return the
other argument for a NaN, which would turn a NaN voltage into a silent ``-Vmax``); ``inf``
is clipped to the bound in both.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

__all__ = ["Ops", "NUMPY", "casadi_ops"]


@dataclass(frozen=True)
class Ops:
    """The operations the equations use, elementwise unless said otherwise."""

    const: Callable[[Any], Any]
    """A constant array (a column vector for 1-D input)."""
    mtimes: Callable[[Any, Any], Any]
    """Matrix product."""
    vcat: Callable[[list[Any]], Any]
    """Vertical concatenation."""
    clip: Callable[[Any, Any, Any], Any]
    """``x`` limited to ``[lo, hi]``; NaN stays NaN."""
    where: Callable[[Any, Any, Any], Any]
    """``a`` where ``cond`` holds, else ``b``."""
    fmax: Callable[[Any, Any], Any]
    fabs: Callable[[Any], Any]
    tanh: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    ca: Any = None
    """The ``casadi`` module (CasADi backend only)."""


NUMPY = Ops(
    const=lambda a: np.asarray(a, dtype=float),
    mtimes=operator.matmul,
    vcat=lambda parts: np.concatenate([np.atleast_1d(p) for p in parts]),
    clip=lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi),
    where=np.where,
    fmax=np.maximum,
    fabs=np.abs,
    tanh=np.tanh,
    sin=np.sin,
    cos=np.cos,
)
"""Evaluate with numpy."""


@cache
def casadi_ops() -> Ops:
    """The CasADi backend: every operation builds a symbolic expression (imported on the
    first call)."""
    import casadi as ca

    def clip(x: Any, lo: Any, hi: Any) -> Any:
        # Comparisons, not fmin/fmax: a NaN fails both tests and passes through.
        return ca.if_else(x < lo, lo, ca.if_else(x > hi, hi, x))

    return Ops(const=lambda a: ca.DM(np.asarray(a, dtype=float)),
               mtimes=ca.mtimes, vcat=lambda parts: ca.vertcat(*parts), clip=clip,
               where=ca.if_else, fmax=ca.fmax, fabs=ca.fabs, tanh=ca.tanh, sin=ca.sin,
               cos=ca.cos, ca=ca)
