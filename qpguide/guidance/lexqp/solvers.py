"""The ``solver`` option of ``"lexqp"``: ``"osqp"`` (default, :mod:`.osqp_`),
``"daqp-hierarchical"`` (:mod:`.daqp_`) or ``"qpsolvers:NAME"`` (:mod:`.qpsolvers_`,
re-built every step); a bare ``NAME`` is refused with the spelling to use.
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
    """The backend named by ``solver`` (module docstring; the other parameters as for
    :class:`~.backend.LexBackend`).

    Raises
    ------
    SolverNotFoundError
        Unknown name, a bare ``qpsolvers`` name, or a solver that is not installed.
    SolverError
        The solver's own setup failed (an ill-conditioned ``Jn``, for instance).
    """
    max_iter = check_max_iter(max_iter)
    if not isinstance(solver, str):
        raise SolverNotFoundError(f"solver: must be a string, got {solver!r}")
    backend: type[LexBackend] = OsqpBackend
    extra: dict[str, str] = {}
    if solver == DAQP_HIERARCHICAL:
        backend = DaqpHierarchicalBackend
    elif solver != DEFAULT_SOLVER:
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
        backend, extra = QpsolversBackend, {"solver": name}
    try:
        return backend(Jn, first, max_iter, solver_options, **extra)
    except ImportError:
        if backend is DaqpHierarchicalBackend:
            raise SolverNotFoundError("solver: 'daqp-hierarchical' needs DAQP; install it with "
                                      "`pip install daqp`") from None
        raise
    except QpguideError:
        raise
    except Exception as exc:
        raise SolverError(f"lexqp: setting up solver {solver!r} failed: {type(exc).__name__}: "
                          f"{exc}; the normalised wheel Jacobian J / qdot_max may be too "
                          "ill-conditioned or extreme (check the radii and the limits)",
                          status=type(exc).__name__, problem=Jn) from exc
