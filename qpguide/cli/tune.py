"""The ``tune`` verb of the command line (argument handling and printing only)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["add_tune_parser", "tune_command"]


def add_tune_parser(sub: Any, cores: int) -> None:
    """Add ``qpguide tune`` to the subparsers ``sub``."""
    from qpguide.cli import EXIT_CODES, SCHEDULER_HELP, add_study_options

    t = sub.add_parser(
        "tune", help="tune a controller's gains and options over a study's scenarios",
        description="Search the decision variables of the study file's [design] section "
                    "(gains, controller options) for the design whose objective, a per-run "
                    "metric aggregated over every scenario of the study, is least while "
                    "the constraints hold in every scenario. Every evaluation is stored "
                    "like a study run, so running the same command again resumes. Writes "
                    "the best design with its metrics per scenario, the convergence "
                    "history, the Pareto front of a second objective, sensitivity sweeps, "
                    "a study file that runs the tuned design, and a PDF report. Exit "
                    "status: 0 when every problem has a feasible design, 2 for an error in "
                    "the study file or an infeasible design; " + EXIT_CODES)
    add_study_options(t, cores, {
        "study": "study file (TOML) with a [design] section, e.g. studies/tune_paper.toml",
        "output": "design folder (default: results/STUDY-NAME); evaluations already stored "
                  "there are reused",
        "jobs": f"runs computed at the same time (default: {cores}); 1 computes them in "
                "this process",
        "executor": "'process' (default): a pool of worker processes per batch of "
                    "candidates; 'dask': one Dask cluster for the whole design (a local one "
                    "of N workers unless --scheduler)",
        "scheduler": "address of a running Dask scheduler, with --executor dask. "
                     f"{SCHEDULER_HELP}",
        "report": "write the PDF report to this file (default: report.pdf in the design "
                  "folder)",
        "no_report": "write no PDF report",
        "fresh": "simulate every evaluation again, even those stored in the folder",
        "quiet": "print no progress (neither per batch nor per run)",
    })

def tune_command(args: argparse.Namespace) -> int:
    """``qpguide tune``: print the tuned designs and write the report unless ``--no-report``."""
    from qpguide.cli.run import draw_report, printed_warnings, study_folder
    from qpguide.design import InfeasibleDesignError, tune
    from qpguide.design.tune import default_folder

    study, out, pdf = study_folder(args, default_folder, "design folder")

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    infeasible: InfeasibleDesignError | None = None
    try:
        with printed_warnings():
            try:
                result = tune(study, out, jobs=args.jobs, executor=args.executor,
                              scheduler=args.scheduler, progress=False, fresh=args.fresh,
                              log=None if args.quiet else log)
            except InfeasibleDesignError as exc:
                if exc.result is None:
                    raise
                infeasible, result = exc, exc.result
    except KeyboardInterrupt:
        print(f"qpguide tune: interrupted; the evaluations so far are stored in {out}, "
              "run the same command again to resume", file=sys.stderr)
        return 130
    print(f"design '{study.name}': {sum(len(p.history) for p in result.problems.values())} "
          f"candidates ({result.executed} runs simulated, {result.reused} reused) in "
          f"{result.wall_time:.1f} s; results in {out}/\n")
    from qpguide.reporting.design_pages import DesignFolder, design_tables, scenario_table
    from qpguide.reporting.tables import to_text

    folder = DesignFolder(out)
    for table in design_tables(folder):
        print(to_text(table), end="\n\n")
    for p in folder.problems:
        print(to_text(scenario_table(folder, p)), end="\n\n")
        if p.get("tuned_study"):
            print(f"tuned study: {out / p['tuned_study']}\n")
    if not args.no_report:
        draw_report(out, pdf)
    if infeasible is not None:
        raise infeasible
    return 0
