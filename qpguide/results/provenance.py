"""Provenance of a results folder: which code computed its runs, and when.

Each run record keeps the provenance of the invocation that computed it
(:func:`run_provenance`); ``environment.json`` summarises those of the study's runs
(:func:`summarise_provenance`), e.g. "110 runs computed at a07be60 (clean) on
2026-12-15 11:13 UTC".
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from qpguide.errors import StudyError
from qpguide.results.integrity import RECORD_FORMAT
from qpguide.util.provenance import command_line

__all__ = ["run_provenance", "summarise_provenance", "describe_provenance", "invocation_record",
           "stored_timing"]


def run_provenance(environment: dict[str, Any]) -> dict[str, Any]:
    """A run's ``"provenance"``: git revision (without ``+dirty``), ``dirty`` (``None``
    outside git), UTC ``date``, versions and machine of the invocation."""
    rev = str(environment.get("git_revision", "unknown"))
    dirty: bool | None = rev.endswith("+dirty")
    rev = rev.removesuffix("+dirty")
    if rev == "unknown":
        dirty = None
    return {"git_revision": rev, "dirty": dirty, "date": str(environment.get("date", "")),
            "versions": environment.get("versions", {}),
            "machine": environment.get("machine", {})}


def _revision_text(rev: str, dirty: bool | None) -> str:
    if rev == "unknown" or not rev:
        return "an unknown revision (not a git checkout)"
    state = "uncommitted changes" if dirty else "clean"
    return f"{rev[:7]} ({state})"


def _date_text(first: str, last: str) -> str:
    a, b = first[:16], last[:16]  # minutes: "2026-12-15 11:13"
    if not a:
        return "an unknown date"
    if a == b:
        return f"{a} UTC"
    return f"{a} - {b} UTC" if a[:10] != b[:10] else f"{a} - {b[11:]} UTC"


def describe_provenance(groups: Sequence[dict[str, Any]], total: int) -> str:
    """One sentence: how many runs were computed at which revision, when (``groups``:
    ``provenance.groups`` of ``environment.json``)."""
    if not groups:
        return "no runs"
    parts = [f"{g['runs']} {'run' if g['runs'] == 1 else 'runs'} computed at "
             f"{_revision_text(g['git_revision'], g['dirty'])} on "
             f"{_date_text(g['first'], g['last'])}" for g in groups]
    if len(parts) == 1:
        return parts[0]
    return f"{total} runs: " + "; ".join(parts)


def summarise_provenance(stamps: Sequence[dict[str, Any]], seed: int | None) -> dict[str, Any]:
    """``environment.json`` from the provenance of each run present: one revision or
    ``"mixed: ..."``, first and last dates, the latest versions and machine, the runs per
    revision, and the folder's ``"format"``."""
    groups: dict[tuple[str, bool | None], dict[str, Any]] = {}
    for p in stamps:
        key = (str(p.get("git_revision", "unknown")), p.get("dirty"))
        date = str(p.get("date", ""))
        g = groups.setdefault(key, {"git_revision": key[0], "dirty": key[1], "runs": 0,
                                    "first": date, "last": date})
        g["runs"] += 1
        g["first"] = min(g["first"], date)
        g["last"] = max(g["last"], date)
    ordered = sorted(groups.values(), key=lambda g: (g["first"], g["git_revision"]))
    latest = max(stamps, key=lambda p: str(p.get("date", "")), default=run_provenance({}))

    def full(g: dict[str, Any]) -> str:
        return g["git_revision"] + ("+dirty" if g["dirty"] else "")

    if len(ordered) == 1:
        revision = full(ordered[0])
    elif ordered:
        revision = "mixed: " + ", ".join(f"{g['runs']} at {full(g)}" for g in ordered)
    else:
        revision = "unknown"
    prov: dict[str, Any] = {"runs": len(stamps), "groups": ordered,
                            "text": describe_provenance(ordered, len(stamps))}
    return {
        "format": RECORD_FORMAT,
        "versions": latest.get("versions", {}),
        "git_revision": revision,
        "dirty": any(bool(g["dirty"]) for g in ordered),
        "seed": seed,
        "date": max((g["last"] for g in ordered), default=""),
        "first_date": min((g["first"] for g in ordered), default=""),
        "machine": latest.get("machine", {}),
        "provenance": prov,
    }


def invocation_record(counts: Mapping[str, Any], stamp: Mapping[str, Any],
                      previous: Mapping[str, Any]) -> dict[str, Any]:
    """The timing record after an invocation that computed runs: its command,
    :func:`run_provenance` ``stamp`` and ``counts``, and ``invocations``, every invocation
    whose runs are present after the ``previous`` record, oldest first."""
    entry = {"command": command_line(), "git_revision": stamp.get("git_revision", "unknown"),
             "dirty": stamp.get("dirty"), "date": stamp.get("date", ""),
             "machine": stamp.get("machine", {}), **counts}
    earlier = previous.get("invocations", [])
    if not isinstance(earlier, list) or counts.get("executed", 0) >= counts.get("runs", 0):
        earlier = []
    return {**entry, "invocations": [*earlier, entry]}


def stored_timing(read: Callable[[], Any]) -> dict[str, Any]:
    """The timing record ``read`` returns, or ``{}`` if it is not readable."""
    try:
        timing = read()
    except StudyError:
        return {}
    return timing if isinstance(timing, dict) else {}
