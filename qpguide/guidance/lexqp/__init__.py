"""``"lexqp"``: lexicographic (strict-priority) QP guidance in twist space.

Modules, one job each (the layout of qpsolvers: one solver per file):

- :mod:`.controller` -- the guidance law (:class:`LexQPGuidance`);
- :mod:`.backend` -- the two-level problem and the base classes of its solvers;
- :mod:`.geometry` -- the closed-form projections (level 2; both levels when decoupled);
- :mod:`.osqp_`, :mod:`.qpsolvers_`, :mod:`.daqp_` -- one solver each;
- :mod:`.solvers` -- the ``solver`` option: names and construction.
"""

from qpguide.guidance.lexqp.controller import LEVEL_NAMES, LexQPGuidance
from qpguide.guidance.lexqp.solvers import backend_names, make_backend

__all__ = ["LEVEL_NAMES", "LexQPGuidance", "backend_names", "make_backend"]
