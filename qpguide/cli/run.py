"""The ``run`` and ``report`` verbs of the command line (argument handling and printing only)."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

from qpguide.errors import OptionError
from qpguide.results.table import with_order
from qpguide.util.safe_io import check_no_link, check_output_path

__all__ = ["run_command", "report_command", "default_report_path", "print_tables",
           "check_writable_folder", "print_warnings", "printed_warnings", "study_folder",
           "report_to", "report_is_current", "draw_report"]


def print_warnings(caught: list[warnings.WarningMessage]) -> None:
    """Print each distinct :class:`UserWarning` of ``caught`` on stderr, once, in order."""
    for message in dict.fromkeys(str(w.message) for w in caught
                                 if issubclass(w.category, UserWarning)):
        print(f"warning: {message}", file=sys.stderr)


@contextlib.contextmanager
def printed_warnings() -> Iterator[None]:
    """Collect the warnings of a command and print them (:func:`print_warnings`) on every
    exit path: a failure or an interruption keeps them."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            print_warnings(caught)


def study_folder(args: argparse.Namespace, default: Any, what: str) -> tuple[Any, Path, Path]:
    """The study of ``run`` or ``tune``, its output folder (``-o``, else ``default(study)``,
    named ``what`` in errors) and the report's path, checked before anything runs."""
    from qpguide.studies.schema import load_study

    study = load_study(args.study)
    out = Path(args.output) if args.output else default(study)
    check_writable_folder(out, "-o" if args.output else what)
    if args.report and Path(args.report).is_dir():
        raise OptionError(f"--report {args.report}: is a folder; give the PDF file to write")
    pdf = Path(args.report) if args.report else default_report_path(out)
    if not args.no_report:
        check_output_path(pdf, "--report")
    return study, out, pdf


def report_to(results: Path, pdf: Path, jobs: int = 1) -> Any:
    """Write the report of the folder ``results`` to ``pdf`` (its pages drawn by ``jobs``
    processes) holding the folder's shared lock.

    Raises
    ------
    StudyError
        ``pdf`` is a symbolic link, folder or special file
        (:func:`~qpguide.util.safe_io.check_output_path`), or a writer holds the lock.
    """
    from qpguide.reporting import write_report
    from qpguide.results.design import is_design_folder
    from qpguide.results.folder import ResultsFolder

    check_output_path(pdf, "report file")
    locked = results
    if is_design_folder(results):
        locked = results / "evaluations"
        check_no_link(locked, results, "evaluations/ folder")
    with ResultsFolder(locked).reading():
        return write_report(results, pdf, jobs=jobs)


def report_is_current(results: Path, pdf: Path) -> bool:
    """Whether ``pdf`` was written after every file of ``results`` (PDF files and ``.lock``
    aside), so drawing it again would draw the same report."""
    try:
        drawn = pdf.stat().st_mtime_ns
    except OSError:
        return False
    for parent, _, names in os.walk(results):
        for name in names:
            if name == ".lock" or name.endswith(".pdf"):
                continue
            try:
                if os.lstat(os.path.join(parent, name)).st_mtime_ns >= drawn:
                    return False
            except OSError:  # removed meanwhile
                continue
    return True


def draw_report(results: Path, pdf: Path, jobs: int = 1) -> None:
    """Write the report unless it is current (:func:`report_is_current`), and say which."""
    if report_is_current(results, pdf):
        print(f"\nreport: {pdf} is up to date (nothing in {results}/ changed since it was "
              f"drawn; 'qpguide report {results}' draws it again)")
        return
    info = report_to(results, pdf, jobs=jobs)
    print(f"\nreport: {info.path} ({info.pages} pages)")


def check_writable_folder(folder: Path, what: str) -> None:
    """Raise :class:`OptionError` naming ``folder`` and the option ``what`` if it cannot
    be a writable folder; creates nothing."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"{what} {folder}: is a file, not a folder (give the path of a "
                          "folder for the results, or move the file away)")
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OptionError(f"{what} {folder}: {probe} is a file, not a folder (give a path "
                          "whose parents are folders)")
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise OptionError(f"{what} {folder}: the folder {probe} is not writable (choose a "
                          "results folder you may write to, with -o)")


def default_report_path(results: Path) -> Path:
    """``<results folder>/report.pdf``: beside the results it was made from (not
    ``reports/``, whose committed example reports a user's run must not overwrite)."""
    return Path(results) / "report.pdf"


def print_tables(rows: list[dict[str, Any]], feasibility: list[dict[str, Any]],
                 file: TextIO | None = None, period: float | None = None) -> None:
    """Print the feasibility, metrics, convergence-order and solver tables as plain text;
    solver lines whose 99th-percentile command time exceeds ``period`` [s] are flagged."""
    from qpguide.reporting import tables as tb  # matplotlib: not before a study is accepted

    out = file if file is not None else sys.stdout
    blocks = [tb.feasibility_table(feasibility), *tb.metrics_tables(rows), tb.order_table(rows),
              tb.solver_table(rows, period)]
    failures = tb.failure_table(rows)
    if failures is not None:
        blocks.append(failures)
    for table in blocks:
        print(tb.to_text(table), end="\n\n", file=out)
    print(tb.METRICS_NOTE, file=out)
    if any("traction peak" in t.header for t in blocks):
        print(tb.TRACTION_NOTE, file=out)
    if any(t.highlight for t in blocks):
        print(tb.HIGHLIGHT_NOTE, file=out)


def run_command(args: argparse.Namespace) -> int:
    """``qpguide run``: print the metrics tables and write the report unless
    ``--no-report``; 0, 1 if some run failed, 130 if interrupted (rerun to resume)."""
    from qpguide.studies.runner import run_study

    study, out, pdf = study_folder(args, lambda s: Path("results") / s.name, "results folder")
    try:
        with printed_warnings():
            outcome = run_study(study, out, jobs=args.jobs, executor=args.executor,
                                scheduler=args.scheduler, progress=not args.quiet,
                                fresh=args.fresh)
    except KeyboardInterrupt:
        print(f"qpguide run: interrupted; finished runs are stored in {out}, run the same "
              "command again to resume", file=sys.stderr)
        return 130
    print(f"study '{study.name}': {len(outcome.rows)} runs ({outcome.executed} executed, "
          f"{outcome.skipped} reused, {outcome.failed} failed) in {outcome.wall_time:.1f} s; "
          f"results in {out}/ ({', '.join(outcome.files)})\n")
    rows = with_order(outcome.rows, study.position_tol, study.heading_tol,
                      study.order_margin)
    print_tables(rows, outcome.feasibility, period=study.dt)
    if not args.no_report:
        draw_report(out, pdf, jobs=args.jobs)
    return 1 if outcome.failed else 0


def report_command(args: argparse.Namespace) -> int:
    """``qpguide report RESULTS_DIR [-o PDF] [--jobs N]``."""
    # write_report opens (and verifies) the folder once; a second Results would hash it twice
    results = Path(args.results)
    pdf = Path(args.output) if args.output else default_report_path(results)
    info = report_to(results, pdf, jobs=args.jobs)
    print(f"report: {info.path} ({info.pages} pages)")
    return 0
