"""The ``qpguide`` command line: a thin layer over the library, no logic of its own.

Verbs: ``check-model``, ``run``, ``report``, ``bench``. ``python -m qpguide``
is the same command.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from qpguide.errors import OptionError, QpguideError

__all__ = ["main", "build_parser", "parse_settings"]


def build_parser() -> argparse.ArgumentParser:
    from qpguide.version import __version__

    p = argparse.ArgumentParser(
        prog="qpguide",
        description="Design, compare and report guidance laws of omnidirectional robots.")
    p.add_argument("--version", action="version", version=f"qpguide {__version__}")
    sub = p.add_subparsers(dest="verb", required=True)

    c = sub.add_parser("check-model", help="print the Lemma 1 analysis of a robot model file")
    c.add_argument("file", help="robot model (TOML)")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="replace a value of the file, by dotted key (a TOML value, e.g. "
                        "dynamics.mu=0.3); repeat for several")

    r = sub.add_parser("run", help="run a study file and print its metrics table")
    r.add_argument("study", help="study file (TOML)")
    r.add_argument("-o", "--output", help="results folder (default: results/<study name>)")
    r.add_argument("--jobs", type=int, default=1, help="parallel worker processes")
    r.add_argument("--executor", choices=("process", "dask"), default="process")
    r.add_argument("--scheduler", help="Dask scheduler address (with --executor dask; "
                   "default: a local cluster of --jobs workers)")
    r.add_argument("--report", nargs="?", const="", default=None, metavar="PDF",
                   help="where to write the PDF report (default: report.pdf in the results folder)")
    r.add_argument("--no-report", action="store_true", help="write no PDF report")
    r.add_argument("--fresh", action="store_true",
                   help="rerun every run, even those already finished in the results folder")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    rep = sub.add_parser("report", help="turn a results folder into a PDF report")
    rep.add_argument("results", help="results folder written by 'qpguide run'")
    rep.add_argument("-o", "--output", help="PDF file (default: report.pdf in the results folder)")

    b = sub.add_parser("bench", help="benchmarks: medians over many repetitions")
    b.add_argument("sections", nargs="*", help="sections to run (default: all)")
    b.add_argument("--quick", action="store_true", help="fewer repetitions")
    return p


def parse_settings(settings: Sequence[str]) -> dict[str, Any]:
    """``["dynamics.mu=0.3", ...]`` as dotted key -> value (a TOML value, else the text).

    Raises
    ------
    OptionError
        An item without ``=`` or without a key.
    """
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


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.verb == "check-model":
            from qpguide.analysis.model_check import describe_model
            from qpguide.robot.loader import load_robot

            robot = load_robot(args.file, analysis_only=True,
                               overrides=parse_settings(args.set))
            print(describe_model(robot))
            return 1 if robot.singular else 0
        if args.verb == "run":
            from qpguide.cli.run import run_command

            return run_command(args)
        if args.verb == "report":
            from qpguide.cli.run import report_command

            return report_command(args)
        if args.verb == "bench":
            from qpguide.bench import main as bench_main

            return bench_main(sections=args.sections, quick=args.quick)
    except QpguideError as exc:
        print(f"qpguide {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    sys.exit(main())
