"""``simulate`` against ``simulate_batch``: run-steps per second of the closed-form laws.

One core; a run-step is one guidance step of one run. ``simulate_batch`` with the
``numba`` and the ``numpy`` kernel (the latter up to :data:`PLAIN_MAX` runs), keeping
the metrics' series or all, on seeded random starts about the paper's circle. The numba
rates exclude compiling; the compile and cache-load times are measured in child
processes with a fresh ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.bench.timing import MODELS, median_wall
from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.loader import load_robot
from qpguide.sim.batch import KERNELS, simulate_batch
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

SIZES = (1, 100, 1000, 10000)
LAWS = ("sigma", "exact")
RECORDS = ("metrics", "full")
PLAIN_MAX = 100
"""Largest batch the plain-Python loop (``kernel="numpy"``) is timed on."""

# A child process: import numba, then the first and a second call of the kernel [s].
_FIRST_CALL = """
import sys, time
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()
from qpguide.bench.batch import _kernel_calls
print(t1 - t0, *_kernel_calls(sys.argv[1], 2)[1])
"""


def _kernel_calls(robot_file: str | Path, n: int) -> tuple[Any, list[float]]:
    """``sigma`` on ``robot_file`` and the wall times [s] of ``n`` calls of its numba kernel
    (2 runs x 10 steps each)."""
    robot = load_robot(robot_file)
    law = make_controller("sigma", robot)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        simulate_batch(robot, law, circle(1.0, 0.2), np.zeros((2, 3)), 0.1, kernel="numba")
        times.append(time.perf_counter() - t0)
    return law, times


def _starts(n: int, seed: int = 1) -> NDArray[np.float64]:
    """Seeded starts about the circle's start: |e_r| in [0.5, 2] m, |e_phi| up to 180 deg."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.5, 2.0, n)
    a = rng.uniform(-math.pi, math.pi, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([1.0 + r * np.cos(a), r * np.sin(a), phi])


def _first_calls(robot_file: Path) -> str:
    """The kernel's first call in this process, and compile / cache-load times measured in
    child processes on a fresh cache."""
    law, (first,) = _kernel_calls(robot_file, 1)
    from qpguide.sim.batch_kernel import loaded_from_cache

    how = "loaded from the cache" if loaded_from_cache(law.kernel) else "compiled"
    lines = [f"numba kernel, first call in this process: {first:.2f} s ({how}; numba imported "
             "before)"]
    with tempfile.TemporaryDirectory(prefix="qpguide-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        times = []
        for _ in range(2):
            done = subprocess.run([sys.executable, "-c", _FIRST_CALL, str(robot_file)],
                                  capture_output=True, text=True, env=env, timeout=600)
            if done.returncode != 0:
                return "\n".join(lines + [f"(child process failed: {done.stderr.strip()[-300:]})"])
            times.append([float(v) for v in done.stdout.split()])
    (imp, compile_s, again), (_, load_s, _) = times
    lines.append(f"numba kernel, new process: compile {compile_s:.2f} s (empty cache), load "
                 f"{load_s:.2f} s (cached), then {again * 1e3:.2f} ms per call of 2 runs x 10 "
                 f"steps; import numba {imp:.2f} s")
    return "\n".join(lines)


def run(quick: bool) -> str:
    robot_file = MODELS / "volksbot.toml"
    robot = load_robot(robot_file)
    ref = circle(1.0, 0.2)
    duration, dt = (2.0, 0.01) if quick else (10.0, 0.01)
    steps = round(duration / dt)
    sizes = SIZES[:3] if quick else SIZES
    notes = _first_calls(robot_file)
    rows = []
    rates: dict[tuple[str, str, str, int], float] = {}
    for name in LAWS:
        law = make_controller(name, robot, priority="position")
        sample = _starts(10 if quick else 30)
        serial = median_wall(lambda law=law, sample=sample: [  # type: ignore[misc]
            simulate(robot, law, ref, p, duration, dt) for p in sample], 3 if quick else 5)
        serial_rate = len(sample) * steps / serial
        for B in sizes:
            starts = _starts(B)
            reps = 3 if B >= 10000 else 5 if B >= 1000 else 9 if B > 1 else 21
            if quick:
                reps = max(3, reps // 3)
            cells = [name, str(B), f"{serial_rate / 1e6:.3f}"]
            for kernel in KERNELS:
                for record in RECORDS:
                    if kernel == "numpy" and B > PLAIN_MAX:
                        cells.append("-")
                        continue
                    wall = median_wall(
                        lambda law=law, starts=starts, kernel=kernel, record=record:  # type: ignore[misc]
                        simulate_batch(robot, law, ref, starts, duration, dt, record=record,
                                       kernel=kernel), reps)
                    rates[(name, kernel, record, B)] = B * steps / wall
                    cells.append(f"{B * steps / wall / 1e6:.2f}")
            for record in RECORDS:
                if B <= PLAIN_MAX:
                    ratio = rates[(name, "numba", record, B)] / rates[(name, "numpy", record, B)]
                    cells.append(f"{ratio:.1f}x")
                else:
                    cells.append("-")
            rows.append(cells)
    table = format_table(
        ["law", "B", "simulate", "numpy, metrics", "numpy, full", "numba, metrics",
         "numba, full", "numba / numpy, metrics", "numba / numpy, full"], rows)
    def slower(kernel: str, B: int) -> str:
        sigma, exact = (rates[(law, kernel, "metrics", B)] for law in ("sigma", "exact"))
        return f"{sigma / exact:.2f}"

    ratio_rows = [[str(B)] + [slower(k, B) if k == "numba" or B <= PLAIN_MAX else "-"
                              for k in KERNELS] for B in sizes]
    ratios = format_table(["B"] + [f"exact / sigma (time, {k}, metrics)" for k in KERNELS],
                          ratio_rows)
    return (f"run-steps per second on one core [M/s], {duration:g} s runs at {1 / dt:g} Hz, "
            f"median over repetitions; numba rates exclude compiling\n{notes}\n{table}\n\n"
            f"{ratios}")
