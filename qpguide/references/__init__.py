"""References: what the robot is asked to follow, ``t -> RefSample``.

Analytic paths and headings (:func:`circle`, ...), a cubic spline through samples
(:func:`from_samples`, :func:`load_samples`), the fastest reference through waypoints
within the wheel limits (:func:`time_optimal`, with toppra), and the paper's feasibility
conditions eqs. (36)-(37) along any of them (:func:`check_feasibility`).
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
