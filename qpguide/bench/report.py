"""Time of the PDF report per page: one process against a pool of two.

A study is run once (``paper_fig4``; ``--quick``: ``aggressive``), then its report drawn
with ``jobs = 1`` and ``jobs = 2`` alternately; the CPU time column is this process's only.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from qpguide.bench.timing import STUDIES, Load
from qpguide.reporting import write_report
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from qpguide.util.text_table import format_table


def run(quick: bool) -> str:
    name, repeats = ("aggressive", 2) if quick else ("paper_fig4", 3)
    load = Load()
    with tempfile.TemporaryDirectory(prefix="qpguide-bench-") as tmp:
        out = Path(tmp) / name
        t0 = time.perf_counter()
        # aggressive's references break eqs. (36)-(37) on purpose
        with warnings.catch_warnings(action="ignore", category=UserWarning):
            outcome = run_study(load_study(STUDIES / f"{name}.toml"), out, jobs=2,
                                progress=False)
        t_run = time.perf_counter() - t0
        wall: dict[int, list[float]] = {1: [], 2: []}
        cpu: dict[int, list[float]] = {1: [], 2: []}
        pages = 0
        for _ in range(repeats):
            for jobs in (1, 2):
                c0, w0 = time.process_time(), time.perf_counter()
                pages = write_report(out, Path(tmp) / f"report{jobs}.pdf", jobs=jobs).pages
                wall[jobs].append(time.perf_counter() - w0)
                cpu[jobs].append(time.process_time() - c0)
        size = (Path(tmp) / "report2.pdf").stat().st_size
    rows = []
    for jobs in (1, 2):
        w, c = float(np.median(wall[jobs])), float(np.median(cpu[jobs]))
        rows.append([f"{name}, {pages} pages, --jobs {jobs}", f"{w:.2f}",
                     f"{1e3 * w / pages:.0f}", f"{c:.2f}"])
    table = format_table(["report", "wall [s]", "wall per page [ms]", "CPU here [s]"], rows)
    return (f"{table}\nmedian of {repeats} reports each; the study's {outcome.executed} runs "
            f"took {t_run:.1f} s (--jobs 2) and are not in the table; the PDF is "
            f"{size / 1e6:.1f} MB\n({load.report()})")
