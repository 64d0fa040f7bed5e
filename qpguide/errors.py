"""One error hierarchy for qpguide.

Every error also subclasses the matching built-in (as python-control does with
``ControlDimension(ValueError)``), so ``except ValueError`` keeps working in
user code. Messages name the file, the field and the fix.
"""

from __future__ import annotations

__all__ = [
    "QpguideError",
    "ModelError",
    "SingularRobotError",
    "StudyError",
    "NonFiniteInputError",
    "InfeasibleReferenceError",
    "SolverError",
]


class QpguideError(Exception):
    """Base class of every error raised by qpguide."""


class ModelError(QpguideError, ValueError):
    """A robot model (file or in-code description) is malformed or non-physical."""


class SingularRobotError(ModelError):
    """The robot violates Lemma 1 (C.1 ``cos gamma_h = 0`` or C.2 ``rank M < 3``)."""


class StudyError(QpguideError, ValueError):
    """A study file is malformed, or names something that does not exist."""


class NonFiniteInputError(QpguideError, ValueError):
    """A pose, reference sample or state holds NaN or infinity."""


class InfeasibleReferenceError(QpguideError, ValueError):
    """A reference violates the feasibility conditions eqs. (36)-(37) where they are required."""


class SolverError(QpguideError, RuntimeError):
    """An optimisation solver failed and no safe fallback was available.

    Attributes
    ----------
    status : str
        The solver's own status string.
    problem : object
        The problem data that was passed to the solver, for debugging.
    """

    def __init__(self, message: str, status: str = "", problem: object = None) -> None:
        super().__init__(message)
        self.status = status
        self.problem = problem
