"""qpguide: task-priority guidance of Swedish-wheeled omnidirectional robots.

The public API is importable from the top level: models (:func:`load_robot`), the
guidance laws (:func:`make_controller`), the paper's saturation law (:func:`sigma`,
:func:`priority_saturation`), references, closed-loop simulation (:func:`simulate`,
and :func:`simulate_batch` for many runs of a closed-form law at once), per-run
metrics (:func:`compute_metrics`) and the errors of :mod:`qpguide.errors`.
"""

from qpguide import references
from qpguide.errors import (
    InfeasibleReferenceError,
    InvalidInputError,
    ModelError,
    NonFiniteInputError,
    OptionError,
    QpguideError,
    SimulationError,
    SingularRobotError,
    SolverError,
    SolverFallbackWarning,
    SolverNotFoundError,
    StudyError,
    UnknownOptionError,
)
from qpguide.guidance import available_controllers, make_controller
from qpguide.metrics import RunMetrics, compute_metrics
from qpguide.references import RefSample, check_feasibility
from qpguide.robot import Robot, Wheel, load_robot
from qpguide.saturation import SaturationResult, priority_saturation, sigma
from qpguide.sim import (
    BatchResult,
    Plant,
    SimResult,
    StoredBatch,
    make_plant,
    simulate,
    simulate_batch,
)
from qpguide.version import __version__

__all__ = ["BatchResult", "StoredBatch", "InfeasibleReferenceError", "InvalidInputError",
           "ModelError", "NonFiniteInputError", "OptionError", "Plant", "QpguideError",
           "RefSample", "Robot", "RunMetrics", "SaturationResult", "SimResult", "SimulationError",
           "SingularRobotError", "SolverError", "SolverFallbackWarning", "SolverNotFoundError",
           "StudyError", "UnknownOptionError", "Wheel", "available_controllers",
           "check_feasibility", "compute_metrics", "load_robot", "make_controller", "make_plant",
           "priority_saturation", "references", "sigma", "simulate", "simulate_batch",
           "__version__"]
