"""Atomic file writes: a killed process leaves the old file or the new one, never half of one."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
from pathlib import Path

__all__ = ["atomic_write", "update_file", "remove_partial_writes", "TMP_PATTERN"]

TMP_PATTERN = re.compile(r"\..+\.[0-9]+\.[0-9a-f]{8}\.tmp")
"""Name of the temporary file of an :func:`atomic_write` (``.<name>.<pid>.<hex>.tmp``)."""


def atomic_write(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file in the same folder, flushed
    (``fsync``) and moved over ``path`` (:func:`os.replace`), with the usual permissions;
    a symbolic link at ``path`` is replaced, never followed.

    Raises
    ------
    OSError
        The file cannot be written; its ``filename`` is ``path``, also when the system
        names none (a full disk during ``write``).
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.parent / f".{p.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, p)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
    except OSError as exc:
        if exc.filename == str(p):
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(p)) from None


def update_file(path: str | Path, data: bytes) -> bool:
    """Write ``data`` to ``path`` atomically unless it is a regular file holding these bytes
    already (its modification time then stays); whether it was written."""
    p = Path(path)
    with contextlib.suppress(OSError):
        if (not p.is_symlink() and p.is_file() and p.stat().st_size == len(data)
                and p.read_bytes() == data):
            return False
    atomic_write(p, data)
    return True


def remove_partial_writes(folder: str | Path) -> list[Path]:
    """Remove the temporary files that interrupted :func:`atomic_write` calls left in
    ``folder`` (not in its subfolders); returns them. Call it only while holding the
    folder's lock: another writer's temporary file would be removed."""
    d = Path(folder)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(d))
    except OSError:
        return removed
    for e in entries:
        if TMP_PATTERN.fullmatch(e.name) and not e.is_dir(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(e.path)
                removed.append(Path(e.path))
    return removed
