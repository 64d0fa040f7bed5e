"""Wall time of whole studies: ``montecarlo`` serial against two processes, the paper study.

A pool's fixed start-up (spawning and importing in the workers) is measured on its own
(the study cut to two steps per run), so the table gives the speed-up measured on the
sample, that of the runs alone, and the one predicted for the whole study. ``--quick``
runs 40 of the 100 random starts (with fewer, the sample's speed-up depends on which
starts it drew).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from qpguide.bench.timing import STUDIES, Load
from qpguide.reporting import write_report
from qpguide.studies.expand import expand
from qpguide.studies.runner import run_study
from qpguide.studies.schema import PlantSpec, Study, load_study
from qpguide.util.text_table import format_table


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


def _startup(study: Study, jobs: int) -> float:
    """Fixed cost of a pool of ``jobs`` workers [s]: the study cut to two steps per run,
    pooled less serial."""
    tiny = replace(study, duration=2 * study.dt)
    serial = _run(tiny, 1, report=False).run
    pooled = _run(tiny, jobs, report=False).run
    return max(pooled - serial, 0.0)


def run(quick: bool) -> str:
    from qpguide.util.provenance import usable_cores

    load = Load()
    mc = load_study(STUDIES / "montecarlo.toml")
    full_runs = len(expand(mc))
    if quick and mc.random_initial is not None:
        mc = replace(mc, random_initial=mc.random_initial.model_copy(update={"count": 40}))
    rows = []
    _run(replace(mc, duration=2 * mc.dt), 1, report=False)  # imports and caches warm
    m1 = _run(mc, 1, report=False)
    m2 = _run(mc, 2, report=False)
    start = _startup(mc, 2)
    n = len(m1.rows)
    k = full_runs / n
    runs_only = m1.run / max(m2.run - start, 1e-9)
    predicted = m1.run * k / (start + max(m2.run - start, 1e-9) * k)
    what = f"montecarlo, {n} of {full_runs} runs" if n < full_runs else f"montecarlo, {n} runs"
    rows.append([f"{what}, --jobs 1", f"{m1.run:.1f}", ""])
    rows.append([f"{what}, --jobs 2", f"{m2.run:.1f}",
                 f"speed-up {m1.run / m2.run:.2f}x measured"])
    rows.append(["  of which pool start-up", f"{start:.1f}",
                 f"speed-up of the runs {runs_only:.2f}x"])
    if n < full_runs:
        rows.append([f"  predicted: all {full_runs} runs, --jobs 2", "",
                     f"speed-up {predicted:.2f}x (start-up paid once)"])
    laws = ""
    if not quick:
        paper = load_study(STUDIES / "paper_fig4.toml")
        kin = replace(paper, plants=(PlantSpec("kinematic", "kinematic"),))
        for jobs in (1, 2):
            p = _run(kin, jobs, report=True)
            rows.append([f"paper_fig4 kinematic, {len(p.rows)} runs, --jobs {jobs}: run",
                         f"{p.run:.1f}", ""])
            rows.append(["  + report", f"{p.report:.1f}",
                         f"total {p.run + p.report:.1f} s (target < 30 s)"])
            if jobs == 1:
                laws = _per_law(p.rows)
    else:
        laws = _per_law(m1.rows)
    table = format_table(["study", "wall [s]", ""], rows)
    where = ("serial paper study" if not quick else
             "serial montecarlo sample (--quick: no paper study)")
    return (f"{table}\nsummed run time per law in the {where} [s]: {laws}\n"
            f"({usable_cores()} usable cores; {load.report()}; wall times include process "
            "start-up)")
