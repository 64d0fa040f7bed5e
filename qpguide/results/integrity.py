"""Whether a run's record and time series are whole, of this format, and belong together.

The checks of :class:`qpguide.results.folder.ResultsFolder`, on resume and for the
report (``docs/guide/results-folders.md``). No file is decompressed before its checksum
matched and the sizes its zip container declares are under :data:`MAX_SERIES_BYTES`.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from qpguide.sim.result import COMPACT_FORMAT

__all__ = ["RECORD_FORMAT", "SERIES_CHECKSUM", "RECORD_CHECKSUM", "MAX_SERIES_BYTES",
           "record_checksum", "RECORD_TYPES", "SERIES_KINDS", "OtherFormatError",
           "format_problem", "record_problem", "series_bytes_problem"]

RECORD_FORMAT = 3
"""Version of the run records (``"format"`` of each; 2 kept no checksum of their own)."""

RECORD_CHECKSUM = "record_sha256"
"""Key of a run record holding the SHA-256 (hex) of the record without this key."""

MAX_SERIES_BYTES = 1 << 30
"""Most bytes a time series may have on disk or declare inflated (10^6 steps: 0.3 GB)."""

SERIES_CHECKSUM = "series_sha256"
"""Key of a run record holding the SHA-256 (hex) of its ``.npz``."""

SERIES_KINDS = ("full", "decimated", "none")
"""Values of ``[storage] series``: every time series, a decimated copy, or none."""

RECORD_TYPES: dict[str, tuple[type, ...]] = {
    "format": (int,), "run_id": (str,), "status": (str,), "error": (str,),
    "fingerprint": (str,), "metrics": (dict,), "wall_time": (int, float), "series": (str,),
    "warnings": (list,), "provenance": (dict,),
}
"""The keys every run record has, and their JSON types."""


class OtherFormatError(ValueError):
    """A file of a results folder is of another format; ``text`` says what was found,
    ``path`` is the file where the check knows it."""

    def __init__(self, text: str, path: Path | None = None) -> None:
        super().__init__(text)
        self.text = text
        self.path = path


def format_problem(found: Any, expected: int, what: str) -> str | None:
    """Why a ``what`` with format number ``found`` is not of format ``expected``, or ``None``."""
    if found == expected and not isinstance(found, bool):
        return None
    if isinstance(found, int) and not isinstance(found, bool) and found > expected:
        return (f"is {what} of format {found}, newer than this qpguide's {expected} (update "
                "qpguide)")
    number = "no format number" if found is None else f"format {found!r}"
    return f"is {what} of an older format ({number}; this qpguide reads format {expected})"


def record_checksum(rec: dict[str, Any]) -> str:
    """SHA-256 (hex) of the compact, key-sorted JSON of ``rec`` without its checksum."""
    body = {k: v for k, v in rec.items() if k != RECORD_CHECKSUM}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()


def record_problem(rec: Any, run_id: str | None = None) -> str | None:
    """What is wrong with a parsed run record of format :data:`RECORD_FORMAT`, or ``None``."""
    if not isinstance(rec, dict):
        return f"is not a JSON object but {type(rec).__name__}"
    missing = [k for k in RECORD_TYPES if k not in rec]
    if missing:
        return f"lacks {', '.join(repr(k) for k in missing)}"
    for k, types in RECORD_TYPES.items():
        v = rec[k]
        if not isinstance(v, types) or isinstance(v, bool):
            return f"has {k!r} of type {type(v).__name__}"
    if rec["status"] not in ("ok", "error"):
        return f"has status {rec['status']!r} (not 'ok' or 'error')"
    if rec["series"] not in SERIES_KINDS:
        return f"has series {rec['series']!r} (not one of {', '.join(SERIES_KINDS)})"
    if run_id is not None and rec["run_id"] != run_id:
        return f"is the record of run {rec['run_id']!r}"
    if rec["status"] == "ok" and rec["series"] != "none":
        if SERIES_CHECKSUM not in rec:
            return f"lacks the checksum of its time series ({SERIES_CHECKSUM!r})"
        if not isinstance(rec[SERIES_CHECKSUM], str):
            return (f"has {SERIES_CHECKSUM!r} of type "
                    f"{type(rec[SERIES_CHECKSUM]).__name__}")
    if rec.get(RECORD_CHECKSUM) != record_checksum(rec):
        what = "lacks" if RECORD_CHECKSUM not in rec else "does not match"
        return (f"{what} the checksum of its contents ({RECORD_CHECKSUM!r}): its metrics "
                "or metadata were edited or damaged")
    return None


def series_bytes_problem(data: bytes, run_id: str, fingerprint: str, checksum: str
                         ) -> str | None:
    """What is wrong with the bytes of ``runs/<id>.npz`` as the series of the run whose
    record keeps ``checksum`` and ``fingerprint``, or ``None``; :class:`OtherFormatError`
    if it has its checksum but another compact format."""
    if hashlib.sha256(data).hexdigest() != checksum:
        return ("does not have the checksum (sha256) in its record: it is damaged, "
                "truncated or was replaced")
    declared = declared_size_problem(data)
    if declared is not None:
        return declared
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            header = json.loads(bytes(z["header_json"]).decode())
        meta = header["meta"]
        storage = header.get("storage")
        if not isinstance(meta, dict):
            raise TypeError("meta is not a table")
    except (OSError, EOFError, ValueError, KeyError, TypeError, AttributeError,
            zipfile.BadZipFile, zlib.error) as exc:
        return f"is not a readable time-series file ({type(exc).__name__}: {exc})"
    found = storage.get("format") if isinstance(storage, dict) else None
    if isinstance(storage, dict):
        inflated = _declared_arrays(storage)
        if inflated is None or inflated > MAX_SERIES_BYTES:
            return (f"declares arrays of {inflated} bytes, more than {MAX_SERIES_BYTES} "
                    "(or shapes that are not whole numbers): it is not a series qpguide wrote")
    problem = format_problem(found, COMPACT_FORMAT, "a time-series file")
    if problem is not None:
        raise OtherFormatError(problem)
    if meta.get("run_id") != run_id:
        return f"holds the time series of run {meta.get('run_id')!r}, not of this run"
    if meta.get("fingerprint") != fingerprint:
        return (f"was computed with fingerprint {meta.get('fingerprint')!r}, its record says "
                f"{fingerprint!r}")
    return None


def declared_size_problem(data: bytes) -> str | None:
    """Why the zip container of a ``.npz`` is refused before anything is inflated (a zip
    bomb, or not a zip file), or ``None``."""
    if len(data) > MAX_SERIES_BYTES:
        return f"is {len(data)} bytes, more than {MAX_SERIES_BYTES}"
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            total = sum(i.file_size for i in z.infolist())
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        return f"is not a readable time-series file ({type(exc).__name__}: {exc})"
    if total > MAX_SERIES_BYTES:
        return (f"declares {total} bytes once inflated, more than {MAX_SERIES_BYTES} (a "
                "compressed file that inflates to far more than a run keeps): it is not a "
                "series qpguide wrote")
    return None


def _declared_arrays(storage: dict[str, Any]) -> int | None:
    """Bytes the arrays of a compact header declare (8 per element at most), or ``None``."""
    arrays = storage.get("arrays")
    if not isinstance(arrays, dict):
        return 0
    total = 0
    for entry in arrays.values():
        shape = entry.get("shape") if isinstance(entry, dict) else None
        if not isinstance(shape, list) or not all(
                isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
            return None
        total += 8 * int(np.prod(shape, dtype=object))
    return total
