"""Timing helpers and the paper scenario's data shared by every benchmark section."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Load", "Timing", "time_calls", "median_wall", "MODELS", "STUDIES", "PAPER_POSE0"]

MODELS = Path(__file__).resolve().parents[2] / "models"
STUDIES = Path(__file__).resolve().parents[2] / "studies"
PAPER_POSE0 = (-1.0, -1.0, math.pi / 2)
"""The start of the paper scenario (Sec. IV, Fig. 4) [m, m, rad]."""


@dataclass(frozen=True)
class Timing:
    """Median and 99th percentile of repeated calls [s]."""

    median: float
    p99: float


def time_calls(fn: Callable[[int], object], n: int, warmup: int = 50) -> Timing:
    """Time ``fn(i)`` for ``i = 0..n-1`` individually (after ``warmup`` calls)."""
    for i in range(warmup):
        fn(i)
    clock = time.perf_counter
    out = np.empty(n)
    for i in range(n):
        t0 = clock()
        fn(i)
        out[i] = clock() - t0
    return Timing(float(np.median(out)), float(np.percentile(out, 99)))


def median_wall(fn: Callable[[], object], reps: int) -> float:
    """Median wall time of ``reps`` calls of ``fn`` [s]."""
    walls = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return float(np.median(walls))


class Load:
    """The machine's load over a stretch of the bench: the load averages at its start and
    end, and how busy the CPUs were in between (``/proc/stat``), with this process's share."""

    def __init__(self) -> None:
        self.start = _load_averages()
        self._stat = _cpu_jiffies()
        self._wall = time.perf_counter()
        self._cpu = time.process_time()

    def report(self) -> str:
        """The load at the start and now, and the CPUs' use in between."""
        end = _load_averages()
        text = f"{self.start} at the start, {end} at the end"
        stat = _cpu_jiffies()
        wall = time.perf_counter() - self._wall
        if self._stat is not None and stat is not None and wall > 0:
            busy = (stat[0] - self._stat[0]) / max(stat[1] - self._stat[1], 1)
            own = (time.process_time() - self._cpu) / wall / (os.cpu_count() or 1)
            text += (f"; CPUs {100 * busy:.0f} % busy in between, this process "
                     f"{100 * own:.0f} % of them")
        return text


def _load_averages() -> str:
    """The machine's load averages (1, 5, 15 min), as ``uptime`` prints them."""
    try:
        one, five, fifteen = os.getloadavg()
    except (AttributeError, OSError):  # pragma: no cover - no load average on this platform
        return "load unknown"
    return f"load {one:.2f} {five:.2f} {fifteen:.2f}"


def _cpu_jiffies() -> tuple[int, int] | None:
    """``(busy, total)`` CPU time of the machine since boot (``/proc/stat``), or None."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return sum(fields) - idle, sum(fields)
