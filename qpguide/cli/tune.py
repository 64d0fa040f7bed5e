"""The ``tune`` verb of the command line (printing only)."""

from __future__ import annotations

import argparse
import sys

__all__ = ["tune_command"]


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
