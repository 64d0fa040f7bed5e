"""The ``qpguide`` command line: a thin layer over the library, no logic of its own.

Verbs: ``check-model``, ``run``, ``tune``, ``report``, ``schema``, ``bench``. Bad input
prints ``qpguide VERB: error: <message>`` and any other exception ``qpguide: internal
error: ...``, without a traceback unless ``--debug`` or ``QPGUIDE_DEBUG=1`` asks for it;
the exit statuses are :data:`EXIT_CODES`.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Sequence
from typing import Any

from qpguide.errors import OptionError, QpguideError
from qpguide.util.provenance import usable_cores

__all__ = ["main", "build_parser", "parse_settings", "debug_enabled", "EXIT_CODES",
           "SCHEDULER_HELP"]

EXIT_CODES = ("exit status 1 if some run failed or for an internal error, 2 for bad input "
              "(a study, model or option error, a damaged or hostile results folder, a file "
              "that cannot be read or written), 3 if a worker process died (rerun to "
              "resume, or with --jobs 1 to find the run), 130 if interrupted.")
"""The exit statuses, as the help of the verbs gives them."""

SCHEDULER_HELP = ("Dask's protocol unpickles the data the scheduler and its workers send, "
                  "so a scheduler can run any code in this process: give only the address "
                  "of a cluster you trust as you trust your own code (docs/guide/trust.md)")
"""What ``--scheduler`` of ``run`` and ``tune`` says about trusting a scheduler."""

DEBUG_ENV = "QPGUIDE_DEBUG"
"""Environment variable that, set to 1, makes every error print its traceback."""


def debug_enabled(flag: bool = False) -> bool:
    """``--debug`` was given, or ``QPGUIDE_DEBUG`` is set to something other than 0."""
    return flag or os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more, got {n}")
    return n


def build_parser() -> argparse.ArgumentParser:
    from qpguide.bench import add_arguments as add_bench_arguments
    from qpguide.version import __version__

    cores = usable_cores()
    p = argparse.ArgumentParser(
        prog="qpguide",
        description="Guidance laws for omnidirectional (Swedish-wheeled) robots: check a "
                    "robot model, run a study that compares laws, robots, references and "
                    "initial conditions, and turn its results into a PDF report.",
        epilog="Examples: qpguide check-model models/volksbot.toml; qpguide run "
               "studies/paper_fig4.toml; qpguide report results/paper_fig4. "
               "Run 'qpguide COMMAND --help' for the options of a command. Exit status: 0 "
               f"on success; {EXIT_CODES} A results folder or study file from someone "
               "else is untrusted input: see docs/guide/trust.md.")
    p.add_argument("--version", action="version", version=f"qpguide {__version__}",
                   help="print the version of qpguide and exit")
    p.add_argument("--debug", action="store_true",
                   help="print the full traceback of an error (also with the environment "
                        f"variable {DEBUG_ENV}=1); give it before the command")
    sub = p.add_subparsers(dest="verb", required=True, metavar="COMMAND")

    c = sub.add_parser(
        "check-model", help="check a robot model file (Lemma 1, speed limits, dynamics)",
        description="Check a robot model against Lemma 1 of the paper (C.1: no wheel "
                    "with a roller angle of 90 deg; C.2: no chassis motion that turns no "
                    "wheel) and print its speed limits, its dynamics and the "
                    "low-level loops designed for it. Exit status: 0 for a regular model, "
                    "1 for a singular one, 2 if the file cannot be read.")
    c.add_argument("file", help="robot model file (TOML), e.g. models/volksbot.toml")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one value of the model without editing the file: a dotted "
                        "key and a TOML value, e.g. --set dynamics.mu=0.3; repeat the "
                        "option to change several values")

    r = sub.add_parser(
        "run", help="run a study file, print its metrics tables and write its report",
        description="Run every combination of robots, laws, priorities, references, "
                    "initial conditions and plants of a study file, store the results in a "
                    "folder, print the metrics tables and write a PDF report. Running the "
                    "same command again reuses the finished runs (an interrupted study "
                    "resumes). Exit status: 0 if every run succeeded; " + EXIT_CODES)
    _study_options(r, cores, {
        "study": "study file (TOML), e.g. studies/paper_fig4.toml",
        "output": "results folder (default: results/STUDY-NAME in the current folder); runs "
                  "already finished there are reused",
        "jobs": "number of runs computed at the same time, each in its own process "
                f"(default: {cores}, the CPU cores this process may use); 1 computes the "
                "runs one after another in this process",
        "executor": "where the runs are computed: 'process' (default) in worker processes "
                    "on this computer, 'dask' on the workers of a Dask cluster (needs the "
                    "distributed package; see --scheduler)",
        "scheduler": "address of a running Dask scheduler, e.g. tcp://host:8786, with "
                     "--executor dask (default: start a local cluster of N workers, N from "
                     f"--jobs). {SCHEDULER_HELP}",
        "report": "write the PDF report to this file (default: report.pdf in the results "
                  "folder), unless it is newer than every file of the folder",
        "no_report": "write no PDF report (the metrics tables are still printed)",
        "fresh": "compute every run again, even those already finished in the results folder",
        "quiet": "show no progress: neither the progress bar on a terminal nor the line "
                 "printed every 5 s when the output goes to a file or pipe",
    }, report={"nargs": "?", "const": "", "default": None})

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
    _study_options(t, cores, {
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

    from qpguide.cli.schema import add_schema_parser

    add_schema_parser(sub)

    rep = sub.add_parser(
        "report", help="turn a results folder into a PDF report",
        description="Write the PDF report of a results folder written by 'qpguide run' "
                    "(the same folder always gives the same file). The folder is verified "
                    "first (every record, series and row of metrics.csv against its "
                    "checksum) and read under a shared lock. Exit status: 0 on success; "
                    + EXIT_CODES)
    rep.add_argument("results", metavar="FOLDER", help="results folder written by 'qpguide run'")
    rep.add_argument("-o", "--output", metavar="PDF",
                     help="PDF file to write (default: report.pdf in the results folder)")
    rep.add_argument("--jobs", type=_jobs, default=cores, metavar="N",
                     help="number of processes that draw the pages at the same time "
                          f"(default: {cores}, the CPU cores this process may use); 1 draws "
                          "them one after another in this process; the pages are the same "
                          "for every N")

    b = sub.add_parser(
        "bench", help="time the laws, solvers, plants and whole studies on this computer",
        description="Benchmarks: medians and 99th percentiles of the time per call of "
                    "every guidance law, solver and plant, and the wall time of whole "
                    "studies serially and on two processes.")
    add_bench_arguments(b)
    return p


def _study_options(p: argparse.ArgumentParser, cores: int, helps: dict[str, str],
                   report: dict[str, Any] | None = None) -> None:
    """The arguments ``run`` and ``tune`` share, with each verb's ``helps`` (by dest);
    ``report``: more keywords of ``--report``."""
    p.add_argument("study", help=helps["study"])
    p.add_argument("-o", "--output", metavar="FOLDER", help=helps["output"])
    p.add_argument("--jobs", type=_jobs, default=cores, metavar="N", help=helps["jobs"])
    p.add_argument("--executor", choices=("process", "dask"), default="process",
                   help=helps["executor"])
    p.add_argument("--scheduler", metavar="ADDRESS", help=helps["scheduler"])
    p.add_argument("--report", metavar="PDF", help=helps["report"], **(report or {}))
    for flag in ("no_report", "fresh", "quiet"):
        p.add_argument("--" + flag.replace("_", "-"), action="store_true", help=helps[flag])


def parse_settings(settings: Sequence[str]) -> dict[str, Any]:
    """``["dynamics.mu=0.3", ...]`` as dotted key -> value (a TOML value, else the text);
    an :class:`OptionError` for an item without ``=`` or a key."""
    import tomllib

    out: dict[str, Any] = {}
    for item in settings:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise OptionError(f"--set {item!r}: give KEY=VALUE, e.g. --set dynamics.mu=0.3")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key.strip()] = value
    return out


def _one_line(text: str, limit: int = 300) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[:limit] + "..."


def _with_source(msg: str, source: str | None) -> str:
    """``msg`` prefixed by ``source`` (the file the command read) unless it names it."""
    if not source or source in msg:
        return msg
    return f"{source}: {msg}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; the exit status (module docstring)."""
    from qpguide.util.provenance import invoked_as

    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    debug = debug_enabled(getattr(args, "debug", False))
    source = {"check-model": getattr(args, "file", None),
              "run": getattr(args, "study", None),
              "tune": getattr(args, "study", None)}.get(args.verb)
    try:
        with invoked_as(argv):
            return _dispatch(args)
    except QpguideError as exc:
        from qpguide.studies.runner import WORKER_DIED_EXIT, WorkerDiedError

        code = WORKER_DIED_EXIT if isinstance(exc, WorkerDiedError) else 2
        if debug:
            traceback.print_exc()
        print(f"qpguide {args.verb}: error: {_with_source(str(exc), source)}", file=sys.stderr)
        return code
    except OSError as exc:
        # A file or folder that cannot be read or written (read-only results folder, a file
        # where a folder should be, disk full): the user's to fix, not a bug.
        if debug:
            traceback.print_exc()
        path = exc.filename if exc.filename is not None else ""
        reason = exc.strerror or str(exc)
        where = f"{path}: " if path else ""
        print(f"qpguide {args.verb}: error: {where}{reason} (check that the path exists, is of "
              "the right kind and may be written)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"qpguide {args.verb}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the last line of defence of the command line
        if debug:
            traceback.print_exc()
        print(f"qpguide: internal error: {type(exc).__name__}: {_one_line(str(exc))} (run "
              "with --debug for the traceback)", file=sys.stderr)
        return 1


def _dispatch(args: argparse.Namespace) -> int:
    if args.verb == "check-model":
        from qpguide.cli.check_model import check_model

        return check_model(args.file, parse_settings(args.set))
    if args.verb == "run":
        from qpguide.cli.run import run_command

        return run_command(args)
    if args.verb == "tune":
        from qpguide.cli.tune import tune_command

        return tune_command(args)
    if args.verb == "report":
        from qpguide.cli.run import report_command

        return report_command(args)
    if args.verb == "schema":
        from qpguide.cli.schema import schema_command

        return schema_command(args)
    if args.verb == "bench":
        from qpguide.bench import main as bench_main

        return bench_main(sections=args.sections, quick=args.quick)
    return 2


if __name__ == "__main__":
    sys.exit(main())
