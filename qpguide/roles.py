"""The parts the built-in laws and plants play in a study, by registry name.

The studies and the report compare the paper's law with the exact scaling and
the optimal references, and the motor-driven plants with the ideal one; they
read these names here (the report imports no controller and no simulator),
and :mod:`qpguide.guidance.registry` and :mod:`qpguide.sim.plants` export
them with the laws and plants they name.
"""

from __future__ import annotations

__all__ = ["PAPER_LAW", "EXACT_SCALING", "OPTIMAL_REFERENCES", "IDEAL_PLANT"]

PAPER_LAW = "sigma"
"""The paper's closed-form law, eqs. (31)-(34): what the studies and the report judge."""

EXACT_SCALING = "exact"
"""The exact sequential scaling of the paper's tasks: how much of the bound
:data:`PAPER_LAW` leaves unused, step by step."""

OPTIMAL_REFERENCES = ("lexqp", "mpc")
"""The laws that solve an optimisation problem: the references :data:`PAPER_LAW` is
judged against."""

IDEAL_PLANT = "kinematic"
"""The plant whose wheels realise every command at once: the one ``simulate_batch``
runs, and the one the motor-driven plants are compared with."""
