"""The parts the built-in laws and plants play in a study, by registry name (here, so
that the report imports no controller and no simulator)."""

from __future__ import annotations

__all__ = ["PAPER_LAW", "EXACT_SCALING", "OPTIMAL_REFERENCES", "IDEAL_PLANT"]

PAPER_LAW = "sigma"
"""The paper's closed-form law, eqs. (31)-(34): what the studies and the report judge."""

EXACT_SCALING = "exact"
"""The exact scaling of the paper's tasks: the bound :data:`PAPER_LAW` leaves unused."""

OPTIMAL_REFERENCES = ("lexqp", "mpc")
"""The optimising laws :data:`PAPER_LAW` is judged against."""

IDEAL_PLANT = "kinematic"
"""The plant whose wheels realise every command at once (``simulate_batch``'s, and the
motor-driven plants' comparison)."""
