"""Priority-aware model predictive guidance (``make_controller("mpc", ...)``): the law
(:mod:`.controller`), its problem (:mod:`.problem`, :mod:`.discretisation`), the solve's
request and plan (:mod:`.plan`), the LTV (:mod:`.ltv`) and nonlinear (:mod:`.nonlinear`,
:mod:`.codegen`) backends and the lexicographic mode's stage 2 (:mod:`.lexicographic`)."""

from qpguide.guidance.mpc.controller import PRIORITY_MODES, SOLVERS, VARIANTS, MPCGuidance
from qpguide.guidance.mpc.problem import MPCProblem

__all__ = ["MPCGuidance", "MPCProblem", "PRIORITY_MODES", "SOLVERS", "VARIANTS"]
