"""``"lexqp"``: lexicographic (strict-priority) QP guidance in twist space: the law
(:mod:`.controller`), its problem (:mod:`.backend`, :mod:`.geometry`) and one module per
solver (:mod:`.solvers` parses the ``solver`` option)."""

from qpguide.guidance.lexqp.controller import LEVEL_NAMES, LexQPGuidance
from qpguide.guidance.lexqp.solvers import backend_names, make_backend

__all__ = ["LEVEL_NAMES", "LexQPGuidance", "backend_names", "make_backend"]
