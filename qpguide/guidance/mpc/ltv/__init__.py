"""The linear time-varying MPC on OSQP (``variant="ltv"``), one job per module.

- :mod:`.solver` -- :class:`LTVSolver`: linearisation, the weighted and the
  lexicographic drivers;
- :mod:`.patterns` -- the fixed sparsity of the QP and its KKT system;
- :mod:`.curvature` -- the convexified curvature of the dynamics in the cost;
- :mod:`.active_set` -- exact solutions from an active set (shortcut and refinement);
- :mod:`.workspace` -- one OSQP problem and its warm-start state;
- :mod:`.compiled` -- the per-step arithmetic compiled (numba; the numpy path's values);
- :mod:`.condensed` -- the QP condensed onto the twists, solved by DAQP (``solver="daqp"``).
"""

from qpguide.guidance.mpc.ltv.active_set import SHORTCUT_CORRECTIONS
from qpguide.guidance.mpc.ltv.solver import (
    OSQP_SETTINGS,
    STAGE1_REGULARISATION,
    LTVSolver,
    QPData,
)

__all__ = ["LTVSolver", "QPData", "OSQP_SETTINGS", "SHORTCUT_CORRECTIONS",
           "STAGE1_REGULARISATION"]
