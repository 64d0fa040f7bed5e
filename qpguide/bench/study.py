"""Wall time of whole studies: ``montecarlo`` serial against two processes, the paper study.

Targets (issue 6): near-linear speed-up of ``montecarlo`` on 2 cores, and the
kinematic paper study plus its report in under 30 s. Every study runs into a
fresh temporary folder, so nothing is reused from an earlier run. The summed
run time per law shows where the time goes (the study machinery itself is
the difference between the wall time and the sum over the laws).
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from qpguide.reporting import write_report
from qpguide.studies.runner import run_study
from qpguide.studies.schema import PlantSpec, Study, load_study
from qpguide.util.text_table import format_table

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@dataclass(frozen=True)
class _Timed:
    run: float
    report: float
    rows: list[dict[str, Any]]


def _run(study: Study, jobs: int, report: bool) -> _Timed:
    """Run (and report) ``study`` in a fresh folder; wall times [s]."""
    with tempfile.TemporaryDirectory(prefix="qpguide-bench-") as tmp:
        out = Path(tmp) / study.name
        t0 = time.perf_counter()
        outcome = run_study(study, out, jobs=jobs, progress=False)
        t_run = time.perf_counter() - t0
        t_rep = 0.0
        if report:
            t0 = time.perf_counter()
            write_report(out, Path(tmp) / f"{study.name}.pdf")
            t_rep = time.perf_counter() - t0
    return _Timed(t_run, t_rep, outcome.rows)


def _per_law(rows: list[dict[str, Any]]) -> str:
    sums: dict[str, float] = {}
    for r in rows:
        sums[r["label"]] = sums.get(r["label"], 0.0) + float(r["wall_time"])
    return ", ".join(f"{k} {v:.1f}" for k, v in sorted(sums.items(), key=lambda x: -x[1]))


def run(quick: bool) -> str:
    mc = load_study(STUDIES / "montecarlo.toml")
    if quick and mc.random_initial is not None:
        mc = replace(mc, random_initial=replace(mc.random_initial, count=20))
    rows = []
    m1 = _run(mc, 1, report=False)
    m2 = _run(mc, 2, report=False)
    n = len(m1.rows)
    rows.append([f"montecarlo, {n} runs, --jobs 1", f"{m1.run:.1f}", ""])
    rows.append([f"montecarlo, {n} runs, --jobs 2", f"{m2.run:.1f}",
                 f"speed-up {m1.run / m2.run:.2f}x"])
    paper = load_study(STUDIES / "paper_fig4.toml")
    kin = replace(paper, plants=(PlantSpec("kinematic", "kinematic"),))
    laws = ""
    for jobs in (1, 2):
        p = _run(kin, jobs, report=True)
        rows.append([f"paper_fig4 kinematic, {len(p.rows)} runs, --jobs {jobs}: run",
                     f"{p.run:.1f}", ""])
        rows.append(["  + report", f"{p.report:.1f}",
                     f"total {p.run + p.report:.1f} s (target < 30 s)"])
        if jobs == 1:
            laws = _per_law(p.rows)
    table = format_table(["study", "wall [s]", ""], rows)
    return (f"{table}\nsummed run time per law in the serial paper study [s]: {laws}\n"
            f"({os.cpu_count()} cores; wall times include process start-up)")
