"""Record packs: the records of one batch of runs in one file, ``runs/batch-<id>.json``.

A batch finishes all at once, so its records are written together, atomically::

    {"format": "qpguide run records", "version": 3, "records": {run_id: record, ...}}

each exactly what ``runs/<run_id>.json`` would hold; readers look there first.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.results.integrity import RECORD_FORMAT, OtherFormatError, format_problem
from qpguide.util.safe_io import read_bytes

__all__ = ["PACK_FORMAT", "PACK_VERSION", "PACK_PREFIX", "pack_name", "pack_bytes",
           "read_pack", "pack_files", "PackIndex", "index_packs"]

PACK_FORMAT = "qpguide run records"
PACK_VERSION = RECORD_FORMAT
"""Version of the pack format: that of the records it holds."""
PACK_PREFIX = "batch-"
MAX_PACK_BYTES = 1 << 30
"""Most bytes a pack may have to be read."""
_PACK_NAME = re.compile(r"batch-[0-9a-f]{16}\.json")


def pack_name(run_ids: Iterable[str]) -> str:
    """File name of the pack of these runs: ``batch-<16 hex digits of their ids>.json``."""
    h = hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:16]
    return f"{PACK_PREFIX}{h}.json"


def pack_bytes(records: Mapping[str, dict[str, Any]]) -> bytes:
    """The pack file of ``records`` (run id -> record)."""
    return json.dumps({"format": PACK_FORMAT, "version": PACK_VERSION, "records": dict(records)},
                      allow_nan=True, separators=(",", ":")).encode()


def read_pack(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """``(records, None)`` (unchecked) or ``(None, problem)``; :class:`OtherFormatError`
    for a pack of another version."""
    try:
        data = json.loads(read_bytes(path, MAX_PACK_BYTES, "pack of run records"))
    except StudyError as exc:  # a link, a special file, too large
        return None, f"cannot be used ({exc})"
    except (OSError, ValueError) as exc:
        return None, f"is not readable JSON ({type(exc).__name__}: {exc})"
    if (not isinstance(data, dict) or data.get("format") != PACK_FORMAT
            or not isinstance(data.get("records"), dict)):
        return None, "is not a pack of run records (no 'format' and 'records')"
    problem = format_problem(data.get("version"), PACK_VERSION, "a pack of run records")
    if problem is not None:
        raise OtherFormatError(problem, path)
    return data["records"], None


def pack_files(runs: Path) -> list[Path]:
    """The pack files of a ``runs/`` folder: ``batch-`` and 16 hex digits (a run id has
    dots, so a run's own record is never taken for one)."""
    if not runs.is_dir():
        return []
    return sorted(p for p in runs.glob(f"{PACK_PREFIX}*.json") if _PACK_NAME.fullmatch(p.name))


@dataclass
class PackIndex:
    """Where every packed record of a ``runs/`` folder is: run id -> (record, newest pack),
    run id -> every pack holding it, and the unreadable and other-version packs with
    their problems."""

    records: dict[str, tuple[Any, Path]] = field(default_factory=dict)
    holders: dict[str, set[Path]] = field(default_factory=dict)
    damaged: list[tuple[Path, str]] = field(default_factory=list)
    other_format: list[tuple[Path, str]] = field(default_factory=list)


def index_packs(runs: Path) -> PackIndex:
    """Read every pack of ``runs`` once, oldest first (by modification time)."""
    index = PackIndex()
    for path in sorted(pack_files(runs), key=_mtime):
        try:
            records, problem = read_pack(path)
        except OtherFormatError as exc:
            index.other_format.append((path, exc.text))
            continue
        if records is None:
            index.damaged.append((path, problem or "cannot be read"))
            continue
        for run_id, rec in records.items():
            index.records[run_id] = (rec, path)
            index.holders.setdefault(run_id, set()).add(path)
    return index


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0
