"""Priority-aware model predictive guidance (``make_controller("mpc", ...)``).

Modules, one job each:

- :mod:`.discretisation` -- the exact pose step, its Jacobians, inverse and
  CasADi counterpart;
- :mod:`.problem` -- horizon, reference preview, cost residuals and limits,
  shared by both backends;
- :mod:`.plan` -- the solve request, the plan and the backend interface;
- :mod:`.ltv` -- linear time-varying MPC: exact active-set solves on OSQP's
  sparse QP (the fast path), or its condensed QP on DAQP;
- :mod:`.nonlinear` -- multiple-shooting NLP in CasADi (SQP with OSQP, or IPOPT);
- :mod:`.lexicographic` -- stage 2 of the lexicographic mode, shared by both;
- :mod:`.codegen` -- optional C code of the NLP, compiled once and cached;
- :mod:`.controller` -- the guidance law: fallbacks, projection onto the bounds.
"""

from qpguide.guidance.mpc.controller import PRIORITY_MODES, SOLVERS, VARIANTS, MPCGuidance
from qpguide.guidance.mpc.problem import MPCProblem

__all__ = ["MPCGuidance", "MPCProblem", "PRIORITY_MODES", "SOLVERS", "VARIANTS"]
