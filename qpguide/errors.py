"""One error hierarchy for qpguide.

Every error also subclasses the matching built-in, so ``except ValueError`` keeps
working, and ``except qpguide.QpguideError`` catches every error qpguide raises.
Messages name the file, the field and the fix.

Hierarchy::

    QpguideError
    |-- ModelError (ValueError)              a robot model file or object is malformed
    |   `-- SingularRobotError               Lemma 1 is violated
    |-- StudyError (ValueError)              a study file is malformed
    |-- OptionError (ValueError)             a bad option value (controller, plant, simulate)
    |   |-- UnknownOptionError (TypeError)   an unknown or misspelt option name
    |   |-- SolverNotFoundError              a solver that is unknown or not installed
    |   `-- SizeLimitError                   a derived size (substeps, ticks, steps) over its limit
    |-- InvalidInputError (ValueError)       a bad argument of a call (time, pose, reference)
    |   |-- NonFiniteInputError              NaN or infinity in a pose, reference or state
    |   |   `-- NonFiniteCommandError        a law would return a NaN or infinite command
    |   `-- InfeasibleReferenceError         a reference violates eqs. (36)-(37) where required
    |-- SolverError (RuntimeError)           a solver failed and no fallback was available
    `-- SimulationError (RuntimeError)       a plant became unstable or non-finite

and the warning :class:`SolverFallbackWarning`.
"""

from __future__ import annotations

__all__ = ["QpguideError", "ModelError", "SingularRobotError", "StudyError", "OptionError",
           "UnknownOptionError", "SolverNotFoundError", "SizeLimitError", "InvalidInputError",
           "NonFiniteInputError", "NonFiniteCommandError", "InfeasibleReferenceError",
           "SolverError", "SimulationError", "SolverFallbackWarning"]


class QpguideError(Exception):
    """Base class of every error raised by qpguide."""


class ModelError(QpguideError, ValueError):
    """A robot model (file or in-code description) is malformed or non-physical."""


class SingularRobotError(ModelError):
    """The robot violates Lemma 1 (C.1 ``cos gamma_h = 0`` or C.2 ``rank M < 3``)."""


class StudyError(QpguideError, ValueError):
    """A study file is malformed, or names something that does not exist."""


class OptionError(QpguideError, ValueError):
    """An option of a controller, a plant, a low-level loop or ``simulate`` has a bad value."""


class UnknownOptionError(OptionError, TypeError):
    """An option name that the component does not have (a ``TypeError`` too, as Python
    raises for an unknown keyword)."""


class SolverNotFoundError(OptionError):
    """A solver name that is unknown, or whose package is not installed."""


class SizeLimitError(OptionError):
    """A size derived from the options or the model (RK4 substeps, low-level ticks,
    simulation steps, MPC horizon steps) exceeds its stated limit."""


class InvalidInputError(QpguideError, ValueError):
    """An argument of a call (time, pose, reference sample) is invalid."""


class NonFiniteInputError(InvalidInputError):
    """A pose, reference sample or state holds NaN or infinity."""


class NonFiniteCommandError(NonFiniteInputError):
    """A guidance law would return NaN or infinite wheel speeds from finite inputs."""


class InfeasibleReferenceError(InvalidInputError):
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


class SimulationError(QpguideError, RuntimeError):
    """A plant could not be advanced: its state became non-finite or its physics unstable."""


class SolverFallbackWarning(RuntimeWarning):
    """A solver failed on some step and a fallback was used (counted in ``fallbacks``;
    issued once per run). ``"lexqp"`` falls back to the closed-form ``"exact"`` law;
    ``"mpc"`` first to its previous plan shifted by one step, then to ``"exact"``."""
