"""Files of a folder that may come from someone else (``docs/guide/trust.md``): no
symbolic link followed, no special file read or replaced, no name that leaves the folder."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from qpguide.errors import StudyError

__all__ = ["NAME_MAX", "read_bytes", "check_no_link", "check_output_path",
           "check_name"]

NAME_MAX = 255
"""Longest file name, in bytes, of the usual file systems (ext4, XFS, APFS, NTFS)."""

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


def check_no_link(path: str | Path, root: str | Path | None = None, what: str = "file") -> None:
    """Refuse a symbolic link at ``path`` or at a folder between ``root`` and it.

    Raises
    ------
    StudyError
        Naming the link, the folder it is in and the fix.
    """
    p = Path(path)
    chain = [p]
    if root is not None:
        r = Path(root)
        q = p.parent
        while q != r and r in q.parents:
            chain.append(q)
            q = q.parent
    for q in chain:
        if os.path.islink(q):
            raise StudyError(f"{q}: is a symbolic link (to {os.readlink(q)!r}); qpguide "
                             f"follows no link in a results folder: replace it by the "
                             f"{what} itself, or rebuild the folder")


def read_bytes(path: str | Path, limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path`` (at most ``limit``; ``what`` it is names it in
    the messages), not following a symbolic link.

    Raises
    ------
    FileNotFoundError
        There is no file.
    StudyError
        ``path`` is a symbolic link, not a regular file, or larger than
        ``limit``; the message names it.
    OSError
        It cannot be read (no permission).
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | _NOFOLLOW | _NONBLOCK)
    except OSError as exc:
        if os.path.islink(p):
            check_no_link(p, what=what)
        raise exc
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise StudyError(f"{p}: is not a regular file but a {_kind(st.st_mode)}; a "
                             f"{what} is a plain file: remove it and rebuild the folder")
        if st.st_size > limit:
            raise StudyError(f"{p}: is {st.st_size} bytes, more than the {limit} bytes a "
                             f"{what} may have; it is not a file qpguide wrote: remove it "
                             "and rebuild the folder")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise StudyError(f"{p}: grew beyond the {limit} bytes a {what} may have while "
                         "it was read")
    return data


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISFIFO(mode):
        return "FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "special file"


def check_output_path(path: str | Path, option: str) -> None:
    """Refuse ``path`` as a file a command writes unless it is a regular file or new (an
    atomic write would replace a link, a device such as ``/dev/null``, a FIFO or a socket).

    Raises
    ------
    StudyError
        ``path`` is a symbolic link, a folder or a special file; the message
        names it, ``option`` (``"-o"``) and the fix.
    """
    p = Path(path)
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise StudyError(f"{option} {p}: is a symbolic link (to {os.readlink(p)!r}); give "
                         "the path of a regular file to write, or remove the link")
    if not stat.S_ISREG(st.st_mode):
        raise StudyError(f"{option} {p}: is a {_kind(st.st_mode)}, not a regular file "
                         "(a special file or folder is never replaced by an output); "
                         "give the path of a file to write")


def check_name(name: str, what: str, where: str | Path) -> str:
    """``name`` (a run id, a robot label read from the file ``where``) if it is a single
    file-name component, else refuse it.

    Raises
    ------
    StudyError
        ``name`` is empty, ``.`` or ``..``, holds a ``/``, ``\\`` or NUL, or
        is longer than :data:`NAME_MAX` bytes.
    """
    bad = (not name or name in (".", "..") or any(c in name for c in "/\\\0")
           or name.startswith(".."))
    if bad:
        raise StudyError(f"{where}: the {what} {name!r} leaves the folder (a name holds no "
                         "'/', '\\', NUL and is not '..'); the file is not one qpguide "
                         "wrote: rebuild the folder")
    if len(name.encode()) > NAME_MAX:
        raise StudyError(f"{where}: the {what} {name[:40]!r}... is {len(name.encode())} bytes, "
                         f"over the file-name limit of {NAME_MAX}")
    return name
