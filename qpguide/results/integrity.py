"""Whether a run's record and time series are whole and belong together.

One set of checks, used by the runner on resume
(:class:`qpguide.studies.storage.ResultsFolder`: a run that fails them is
computed again) and by the report (:class:`qpguide.reporting.results.Results`:
a folder that fails them is refused):

- a record is a JSON object with the keys of :data:`RECORD_TYPES` of their
  types (:func:`record_problem`);
- its ``.npz`` has the SHA-256 the record keeps under :data:`SERIES_CHECKSUM`
  (records of earlier versions have none: the zip's own CRCs are checked
  instead), opens, and its ``meta`` names the run and the record's
  fingerprint where it has them (:func:`series_problem`).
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

__all__ = ["SERIES_CHECKSUM", "RECORD_TYPES", "record_problem", "series_problem",
           "series_bytes_problem", "series_fingerprint"]

SERIES_CHECKSUM = "series_sha256"
"""Key of a run record holding the SHA-256 (hex) of its ``.npz``."""

RECORD_TYPES: dict[str, tuple[type, ...]] = {
    "status": (str,), "error": (str,), "fingerprint": (str,), "metrics": (dict,),
    "wall_time": (int, float),
}
"""The keys every run record has, and their JSON types."""


def record_problem(rec: Any, run_id: str | None = None) -> str | None:
    """What is wrong with a parsed run record, or ``None`` if it is usable.

    A usable record is a JSON object with the keys of ``RECORD_TYPES`` of
    their types, ``status`` ``"ok"`` or ``"error"``, the run id ``run_id``
    (when it has one and ``run_id`` is given) and, if it has a checksum, a
    string one. ``provenance``, ``warnings`` and the checksum are optional
    (records of earlier versions lack them).
    """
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
    if run_id is not None and "run_id" in rec and rec["run_id"] != run_id:
        return f"is the record of run {rec['run_id']!r}"
    if SERIES_CHECKSUM in rec and not isinstance(rec[SERIES_CHECKSUM], str):
        return f"has {SERIES_CHECKSUM!r} of type {type(rec[SERIES_CHECKSUM]).__name__}"
    for k, types in (("warnings", (list,)), ("provenance", (dict,))):
        if k in rec and not isinstance(rec[k], types):
            return f"has {k!r} of type {type(rec[k]).__name__}"
    return None


def series_problem(path: Path, run_id: str, fingerprint: str | None,
                   checksum: str | None) -> str | None:
    """What is wrong with the time series of a run, or ``None`` if it belongs to its record.

    Parameters
    ----------
    path : Path
        ``runs/<id>.npz``.
    run_id : str
        The run it must hold (``meta["run_id"]``, if the file has one).
    fingerprint : str or None
        The fingerprint of its record (``meta["fingerprint"]``, if the file
        has one; files of earlier versions do not).
    checksum : str or None
        The SHA-256 of its record; ``None`` (records of earlier versions):
        the CRCs of the zip entries are checked instead.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return "is missing"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    return series_bytes_problem(data, run_id, fingerprint, checksum)


def series_bytes_problem(data: bytes, run_id: str, fingerprint: str | None,
                         checksum: str | None) -> str | None:
    """:func:`series_problem` of the bytes of a run's ``.npz`` already read."""
    if checksum is not None and hashlib.sha256(data).hexdigest() != checksum:
        return ("does not have the checksum (sha256) in its record: it is damaged, "
                "truncated or was replaced")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if checksum is None and z.zip.testzip() is not None:
                return "is damaged (a CRC of the zip does not match)"
            header = json.loads(bytes(z["header_json"]).decode())
        meta = header["meta"]
        if not isinstance(meta, dict):
            raise TypeError("meta is not a table")
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile,
            zlib.error) as exc:
        return f"is not a readable time-series file ({type(exc).__name__}: {exc})"
    if "run_id" in meta and meta["run_id"] != run_id:
        return f"holds the time series of run {meta['run_id']!r}, not of this run"
    if fingerprint is not None and "fingerprint" in meta and meta["fingerprint"] != fingerprint:
        return (f"was computed with fingerprint {meta['fingerprint']!r}, its record says "
                f"{fingerprint!r}")
    return None


def series_fingerprint(path: Path) -> str | None:
    """``meta["fingerprint"]`` of a readable ``.npz``, or ``None``."""
    try:
        with np.load(path, allow_pickle=False) as z:
            fp = json.loads(bytes(z["header_json"]).decode())["meta"].get("fingerprint")
    except (OSError, EOFError, ValueError, KeyError, TypeError, AttributeError,
            zipfile.BadZipFile, zlib.error):
        return None
    return fp if isinstance(fp, str) else None
