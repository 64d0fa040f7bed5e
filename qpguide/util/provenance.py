"""What a results folder records about where it came from: versions, revision, machine."""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextvars import ContextVar
from importlib import metadata
from pathlib import Path
from typing import Any

from qpguide.version import __version__

__all__ = ["environment", "machine", "versions", "git_revision", "command_line",
           "invoked_as", "usable_cores"]

PACKAGES = ("numpy", "scipy", "casadi", "osqp", "qpsolvers", "daqp", "mujoco", "control",
            "matplotlib")


def versions() -> dict[str, str]:
    """Versions of Python, of the running qpguide (its ``__version__``, not the metadata
    an editable install leaves stale) and of the packages results depend on."""
    out = {"python": platform.python_version(), "qpguide": __version__}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


RESULT_SOURCES = ("qpguide", "models", "studies", "pyproject.toml")
"""Paths of the source tree whose changes can change a result."""


def git_revision() -> str:
    """The revision of the qpguide source tree (``"unknown"`` outside git), with ``+dirty``
    when :data:`RESULT_SOURCES` have uncommitted changes (generated reports do not count)."""
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                *RESULT_SOURCES], cwd=root, capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def machine() -> dict[str, Any]:
    """CPU model, core count and operating system."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "system": platform.platform(),
            "hostname": platform.node()}


_COMMAND: ContextVar[str | None] = ContextVar("qpguide_command", default=None)


@contextlib.contextmanager
def invoked_as(argv: Sequence[str]) -> Iterator[None]:
    """Make :func:`command_line` ``qpguide ARGV`` meanwhile (the command line's ``main``)."""
    token = _COMMAND.set(shlex.join(["qpguide", *argv]))
    try:
        yield
    finally:
        _COMMAND.reset(token)


def command_line() -> str:
    """The command of this invocation as a shell would take it: ``qpguide ...`` under
    :func:`invoked_as`, else the interpreter's command line, named without its folder and
    with absolute paths under the current folder made relative (it travels with results)."""
    recorded = _COMMAND.get()
    words = shlex.split(recorded) if recorded else [
        Path(sys.orig_argv[0]).name if sys.orig_argv else "python", *sys.orig_argv[1:]]
    return shlex.join(_relative(w) for w in words)


def _relative(word: str) -> str:
    """``word`` relative to the current folder if it is an absolute path below it."""
    if not os.path.isabs(word):
        return word
    try:
        return Path(word).relative_to(Path.cwd()).as_posix() or "."
    except ValueError:
        return word


def environment(seed: int | None) -> dict[str, Any]:
    """The record written to ``environment.json``."""
    return {
        "versions": versions(),
        "git_revision": git_revision(),
        "seed": seed,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "machine": machine(),
    }
