"""Closed-loop simulation: plants, sensing, the simulator and its result type."""

from qpguide.sim.batch import BatchResult, StoredBatch, simulate_batch
from qpguide.sim.plants import PLANTS, Plant, PlantRun, make_plant
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import simulate, step_count

__all__ = ["PLANTS", "BatchResult", "Plant", "PlantRun", "SimResult", "StoredBatch",
           "make_plant", "simulate", "simulate_batch", "step_count"]
