"""qpguide: task-priority guidance of Swedish-wheeled omnidirectional robots.

The public API, importable from the top level:

- :func:`load_robot`, :class:`Robot`, :class:`Wheel` -- models and Lemma 1;
- :func:`make_controller`, :func:`available_controllers` -- the guidance laws;
- :func:`sigma`, :func:`priority_saturation` -- the paper's saturation law;
- :class:`RefSample` and :mod:`qpguide.references` -- references;
- :func:`simulate`, :class:`SimResult`, :func:`make_plant`, :class:`Plant` --
  closed-loop simulation on the kinematic, dynamic and MuJoCo plants;
- :func:`simulate_batch`, :class:`BatchResult`, :class:`StoredBatch` -- many runs of a closed-form
  law on the kinematic plant at once (starts and gains per run);
- :func:`compute_metrics` -- per-run metrics;
- the errors of :mod:`qpguide.errors` and :class:`SolverFallbackWarning`.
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
