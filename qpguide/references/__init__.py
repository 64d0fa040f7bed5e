"""References: what the robot is asked to follow, ``t -> RefSample``.

- :mod:`.analytic`: paths (constant point, straight line, circle,
  lemniscate) and headings (constant, constant rate) with exact derivatives;
- :mod:`.sampled`: a cubic spline through samples ``(t, x, y, phi)``
  (:func:`from_samples`, :func:`load_samples`: a planner's path, a logged
  run, a CSV file);
- :mod:`.time_optimal`: the fastest reference through waypoints within the
  wheel limits (:func:`time_optimal`, with toppra);
- :mod:`.feasibility`: the paper's feasibility conditions eqs. (36)-(37)
  along any of them (:func:`check_feasibility`), and where they break.
"""

from __future__ import annotations

from qpguide.references.analytic import (
    Circle,
    ConstantHeading,
    ConstantPoint,
    Heading,
    HeadingRate,
    Lemniscate,
    Path,
    PathHeadingReference,
    Reference,
    RefSample,
    StraightLine,
    circle,
    constant_pose,
    lemniscate,
    straight_line,
)
from qpguide.references.feasibility import FeasibilityReport, check_feasibility
from qpguide.references.sampled import SampledReference, from_samples, load_samples
from qpguide.references.time_optimal import time_optimal

__all__ = ["RefSample", "Reference", "Path", "Heading", "ConstantPoint", "StraightLine", "Circle",
           "Lemniscate", "ConstantHeading", "HeadingRate", "PathHeadingReference", "constant_pose",
           "straight_line", "circle", "lemniscate", "FeasibilityReport", "check_feasibility",
           "SampledReference", "from_samples", "load_samples", "time_optimal"]
