"""Controller design by optimisation: tune gains and options over a study's scenarios.

A study file's ``[design]`` section (:mod:`~qpguide.design.schema`) names the law and
priority, the decision variables with their bounds, the objective (a per-run metric
aggregated over the scenarios) and the constraints that must hold in every scenario.
:func:`tune` searches it with scipy's differential evolution (or a grid), every
evaluation stored like a study run, and writes the design folder: the best design with
its metrics per scenario, the convergence history, the Pareto front of a second
objective, sensitivity sweeps and a tuned study file. ``qpguide tune STUDY.toml`` is its
command line, ``qpguide report <design folder>`` its PDF report.
"""

from qpguide.design.result import DesignResult, InfeasibleDesignError, ProblemResult
from qpguide.design.schema import DesignSpec, parse_design
from qpguide.design.tune import tune

__all__ = ["tune", "DesignResult", "ProblemResult", "InfeasibleDesignError", "DesignSpec",
           "parse_design"]
