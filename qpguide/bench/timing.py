"""Timing helpers shared by every benchmark section."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["Timing", "time_calls"]


@dataclass(frozen=True)
class Timing:
    """Median and 99th percentile of repeated calls [s]."""

    median: float
    p99: float
    n: int

    def us(self) -> str:
        return f"{self.median * 1e6:9.2f} {self.p99 * 1e6:9.2f}"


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
    return Timing(float(np.median(out)), float(np.percentile(out, 99)), n)
