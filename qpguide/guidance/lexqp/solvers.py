"""The ``solver`` option of ``"lexqp"``: names, and the backend each one builds.

``"osqp"`` (default): OSQP's own API, set up once, warm-started
(:mod:`.osqp_`). ``"daqp-hierarchical"``: DAQP's hierarchical mode
(:mod:`.daqp_`). ``"qpsolvers:NAME"``: ``qpsolvers`` backend ``NAME``,
re-built every step (:mod:`.qpsolvers_`); ``"qpsolvers:osqp"`` is OSQP
re-built every step. One spelling per solver: a bare ``NAME`` is refused
with the spelling to use.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import QpguideError, SolverError, SolverNotFoundError
from qpguide.guidance.lexqp.backend import LexBackend, check_max_iter
from qpguide.guidance.lexqp.daqp_ import DAQP_HIERARCHICAL, DaqpHierarchicalBackend
from qpguide.guidance.lexqp.osqp_ import OsqpBackend
from qpguide.guidance.lexqp.qpsolvers_ import QpsolversBackend

__all__ = ["DEFAULT_SOLVER", "DAQP_HIERARCHICAL", "QPSOLVERS_PREFIX", "backend_names",
           "make_backend"]

Array = NDArray[np.float64]

DEFAULT_SOLVER = "osqp"
QPSOLVERS_PREFIX = "qpsolvers:"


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
    return tuple(names)


def make_backend(solver: str, Jn: Array, first: Sequence[int],
                 max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> LexBackend:
    """The backend named by ``solver`` (module docstring), built at the backend boundary.

    Every failure of the solver's own setup (OSQP's ``OSQPException`` on an
    ill-conditioned or degenerate ``Jn``, a backend's ``RuntimeError``) is a
    :class:`~qpguide.errors.SolverError`; qpguide's own errors pass unchanged.

    Parameters
    ----------
    solver : str
    Jn, first, max_iter, solver_options
        See :class:`~.backend.LexBackend`.

    Raises
    ------
    SolverNotFoundError
        Unknown name, a bare ``qpsolvers`` name, or a solver that is not installed.
    SolverError
        The solver refused to set up the problem.
    """
    try:
        return _make_backend(solver, Jn, first, max_iter, solver_options)
    except (QpguideError, ImportError):
        raise
    except Exception as exc:
        raise SolverError(f"lexqp: setting up solver {solver!r} failed: {type(exc).__name__}: "
                          f"{exc}; the normalised wheel Jacobian J / qdot_max may be too "
                          "ill-conditioned or extreme (check the radii and the limits)",
                          status=type(exc).__name__, problem=Jn) from exc


def _make_backend(solver: str, Jn: Array, first: Sequence[int],
                 max_iter: int | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> LexBackend:
    """:func:`make_backend` without its translation of the solver's own set-up errors."""
    max_iter = check_max_iter(max_iter)
    if not isinstance(solver, str):
        raise SolverNotFoundError(f"solver: must be a string, got {solver!r}")
    if solver == DEFAULT_SOLVER:
        return OsqpBackend(Jn, first, max_iter, solver_options)
    if solver == DAQP_HIERARCHICAL:
        try:
            return DaqpHierarchicalBackend(Jn, first, max_iter, solver_options)
        except ImportError:
            raise SolverNotFoundError("solver: 'daqp-hierarchical' needs DAQP; install it with "
                                      "`pip install daqp`") from None
    import qpsolvers

    if not solver.startswith(QPSOLVERS_PREFIX):
        hint = (f"; for the qpsolvers backend write '{QPSOLVERS_PREFIX}{solver}'"
                if solver in qpsolvers.available_solvers else "")
        raise SolverNotFoundError(f"solver: unknown value {solver!r}{hint}; use one of "
                                  f"{', '.join(backend_names())}")
    name = solver[len(QPSOLVERS_PREFIX):]
    if name not in qpsolvers.available_solvers:
        raise SolverNotFoundError(
            f"solver: unknown value {solver!r}; use one of {', '.join(backend_names())} "
            f"(other qpsolvers backends: `pip install qpsolvers[{name}]`)")
    return QpsolversBackend(Jn, first, max_iter, solver_options, solver=name)
