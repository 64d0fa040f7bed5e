"""``simulate`` against ``simulate_batch``: run-steps per second of the closed-form laws.

One process (one core). A run-step is one guidance step of one run (a
command and a plant step). ``simulate`` runs one run at a time, so its rate
does not depend on ``B``: it is measured on a sample of the same starts.
``simulate_batch`` advances all ``B`` runs together; it is measured keeping
only the metrics' series (what a metrics-only study does) and, up to
``B = 1000``, keeping every series. The starts are seeded random errors as in
``montecarlo`` (most runs saturate for seconds), on the paper's Volksbot and
circle, 10 s at 100 Hz.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.loader import load_robot
from qpguide.sim.batch import simulate_batch
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

MODELS = Path(__file__).resolve().parents[2] / "models"
SIZES = (1, 100, 1000, 10000)
LAWS = ("sigma", "exact")


def _starts(n: int, seed: int = 1) -> NDArray[np.float64]:
    """Seeded starts about the circle's start: |e_r| in [0.5, 2] m, |e_phi| up to 180 deg."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.5, 2.0, n)
    a = rng.uniform(-math.pi, math.pi, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([1.0 + r * np.cos(a), r * np.sin(a), phi])


def _median_wall(fn: Callable[[], object], reps: int) -> float:
    walls = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return float(np.median(walls))


def run(quick: bool) -> str:
    robot = load_robot(MODELS / "volksbot.toml")
    ref = circle(1.0, 0.2)
    duration, dt = (2.0, 0.01) if quick else (10.0, 0.01)
    steps = round(duration / dt)
    sizes = SIZES[:3] if quick else SIZES
    rows = []
    rates: dict[tuple[str, int], float] = {}
    for name in LAWS:
        law = make_controller(name, robot, priority="position")
        sample = _starts(10 if quick else 30)
        serial = _median_wall(lambda law=law, sample=sample: [  # type: ignore[misc]
            simulate(robot, law, ref, p, duration, dt) for p in sample], 3 if quick else 5)
        serial_rate = len(sample) * steps / serial
        for B in sizes:
            starts = _starts(B)
            reps = 3 if B >= 10000 else 5 if B >= 1000 else 9 if B > 1 else 21
            if quick:
                reps = max(3, reps // 3)
            lean = _median_wall(lambda law=law, starts=starts: simulate_batch(  # type: ignore[misc]
                robot, law, ref, starts, duration, dt, record="metrics"), reps)
            lean_rate = B * steps / lean
            rates[(name, B)] = lean_rate
            full_txt = "-"
            if B <= 1000:
                full = _median_wall(lambda law=law, starts=starts: simulate_batch(  # type: ignore[misc]
                    robot, law, ref, starts, duration, dt, record="full"), reps)
                full_txt = f"{B * steps / full / 1e6:.2f}"
            rows.append([name, str(B), f"{serial_rate / 1e6:.3f}", f"{lean_rate / 1e6:.2f}",
                         full_txt, f"{lean_rate / serial_rate:.1f}x"])
    table = format_table(
        ["law", "B", "simulate [M/s]", "batch, metrics [M/s]", "batch, full [M/s]",
         "batch / simulate"], rows)
    ratio = [[str(B), f"{rates[('sigma', B)] / rates[('exact', B)]:.2f}"] for B in sizes]
    ratios = format_table(["B", "exact / sigma (time, batch, metrics)"], ratio)
    return (f"run-steps per second on one core, {duration:g} s runs at {1 / dt:g} Hz, "
            f"median over repetitions\n{table}\n\n{ratios}")
