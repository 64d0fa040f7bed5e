"""Closed-loop simulation: plants, the simulator and its result type."""

from qpguide.sim.kinematic import integrate_pose
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import PLANTS, simulate

__all__ = ["PLANTS", "SimResult", "integrate_pose", "simulate"]
