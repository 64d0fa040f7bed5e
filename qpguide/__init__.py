"""qpguide: task-priority guidance of Swedish-wheeled omnidirectional robots.

The public API, importable from the top level:

- :func:`load_robot`, :class:`Robot`, :class:`Wheel` -- models and Lemma 1;
- :func:`make_controller`, :func:`available_controllers` -- the guidance laws;
- :func:`sigma`, :func:`priority_saturation` -- the paper's saturation law;
- :class:`RefSample` and :mod:`qpguide.references` -- references;
- :func:`simulate`, :class:`SimResult` -- closed-loop simulation;
- :func:`compute_metrics` -- per-run metrics.
"""

from qpguide import references
from qpguide.errors import (
    InfeasibleReferenceError,
    ModelError,
    NonFiniteInputError,
    QpguideError,
    SingularRobotError,
    SolverError,
    StudyError,
)
from qpguide.guidance import available_controllers, make_controller
from qpguide.metrics import RunMetrics, compute_metrics
from qpguide.references import RefSample, check_feasibility
from qpguide.robot import Robot, Wheel, load_robot
from qpguide.saturation import SaturationResult, priority_saturation, sigma
from qpguide.sim import SimResult, simulate

__version__ = "0.1.0"

__all__ = [
    "InfeasibleReferenceError",
    "ModelError",
    "NonFiniteInputError",
    "QpguideError",
    "RefSample",
    "Robot",
    "RunMetrics",
    "SaturationResult",
    "SimResult",
    "SingularRobotError",
    "SolverError",
    "StudyError",
    "Wheel",
    "available_controllers",
    "check_feasibility",
    "compute_metrics",
    "load_robot",
    "make_controller",
    "priority_saturation",
    "references",
    "sigma",
    "simulate",
    "__version__",
]
