"""The linear time-varying MPC (``variant="ltv"``): :class:`~.solver.LTVSolver` on OSQP
(:mod:`.solver`), with the fixed sparsity of its QP (:mod:`.patterns`), the dynamics'
curvature (:mod:`.curvature`), exact active-set solves (:mod:`.active_set`), the OSQP
workspace (:mod:`.workspace`), the compiled step (:mod:`.compiled`) and the condensed QP on
DAQP (:mod:`.condensed`)."""

from qpguide.guidance.mpc.ltv.solver import LTVSolver

__all__ = ["LTVSolver"]
