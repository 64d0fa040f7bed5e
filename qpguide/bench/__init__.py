"""``qpguide bench``: medians over many repetitions, side by side in one run; each section
is a module with a ``run(quick: bool) -> str`` function (:data:`SECTIONS`)."""

from __future__ import annotations

import argparse
import importlib
import platform
import sys
import time
from collections.abc import Sequence

__all__ = ["SECTIONS", "add_arguments", "build_parser", "main"]

SECTIONS: dict[str, str] = {name: f"qpguide.bench.{name}" for name in (
    "guidance", "batch", "mpc", "qp", "study", "dynamic", "mujoco", "report")}
"""Section name -> module with ``run(quick: bool) -> str``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the bench's arguments, ``[SECTION ...] [--quick]``, to ``parser``."""
    parser.add_argument("sections", nargs="*", metavar="SECTION",
                        help=f"sections to run, any of: {', '.join(SECTIONS)} (default: all)")
    parser.add_argument("--quick", action="store_true",
                        help="fewer repetitions and smaller studies, to finish in about a "
                             "minute")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m qpguide.bench [SECTION ...] [--quick]``."""
    parser = argparse.ArgumentParser(
        prog="python -m qpguide.bench",
        description="Benchmarks: medians and 99th percentiles of the time per call of "
                    "every guidance law, solver and plant, and the wall time of whole "
                    "studies serially and on two processes. The same as 'qpguide bench'.")
    add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None, sections: Sequence[str] | None = None,
         quick: bool = False) -> int:
    """Run the benchmark ``sections`` (default: all) and print their tables; the exit
    status, 0, or 2 for an unknown section. ``argv`` (``[SECTION ...] [--quick]``, as
    ``python -m qpguide.bench`` takes it) replaces ``sections`` and ``quick``."""
    if argv is not None:
        args = build_parser().parse_args(list(argv))
        quick = args.quick
        sections = args.sections
    names = list(sections) if sections else list(SECTIONS)
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        print(f"qpguide bench: unknown section(s) {', '.join(unknown)}; "
              f"available: {', '.join(SECTIONS)}", file=sys.stderr)
        return 2
    from qpguide.util.provenance import machine

    m = machine()
    print(f"qpguide bench, {time.strftime('%Y-%m-%d %H:%M')} on {m['cpu']}, {m['cores']} "
          f"cores, Python {platform.python_version()}")
    print("times per call: median and 99th percentile over many repetitions\n")
    for n in names:
        mod = importlib.import_module(SECTIONS[n])
        t0 = time.perf_counter()
        text = mod.run(quick)
        print(f"== {n} ({time.perf_counter() - t0:.1f} s)\n{text}\n")
    return 0
