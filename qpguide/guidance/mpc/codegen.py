"""C code of the nonlinear MPC's NLP functions, compiled once and cached (``codegen=True``).

The library is cached under ``$XDG_CACHE_HOME/qpguide/mpc`` (or ``~/.cache/qpguide/mpc``),
keyed by a hash of the source and the compiler, and loaded only while it has the SHA-256
recorded beside it (:func:`verified_library`). Measured (H = 20): the function evaluations
take 0.018 ms instead of 0.063 ms, a few per cent of the step; compiling takes seconds.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

from qpguide.errors import SolverError

__all__ = ["cache_dir", "compiled_nlpsol", "COMPILER_FLAGS", "verified_library",
           "record_library"]

COMPILER_FLAGS = ("-O1", "-shared", "-fPIC")
"""Flags of the compile (``-O1``: most of ``-O2``'s speed at a fraction of its compile time)."""


def cache_dir() -> Path:
    """The directory of the compiled libraries (created on demand)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "qpguide" / "mpc"


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise SolverError("codegen=True needs a C compiler (gcc or cc on PATH, or $CC); "
                          "install one or use codegen=False")
    return cc


def _hash_file(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def record_library(library: Path) -> None:
    """Store the SHA-256 of a library just compiled beside it (``<name>.so.sha256``)."""
    digest = hashlib.sha256(library.read_bytes()).hexdigest()
    tmp = _hash_file(library).with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(digest + "\n", encoding="ascii")
    tmp.replace(_hash_file(library))


def verified_library(library: Path) -> bool:
    """Whether the cached ``library`` has the SHA-256 recorded when it was compiled.

    Neither file may be a symbolic link, and the library must belong to this
    user and be writable by no one else; otherwise it is compiled again.
    """
    digest_file = _hash_file(library)
    if library.is_symlink() or digest_file.is_symlink() or not library.is_file():
        return False
    st = library.stat()
    if (hasattr(os, "getuid") and st.st_uid != os.getuid()) or st.st_mode & 0o022:
        return False
    try:
        want = digest_file.read_text(encoding="ascii").strip()
        return hashlib.sha256(library.read_bytes()).hexdigest() == want
    except (OSError, UnicodeDecodeError):
        return False


def compiled_nlpsol(name: str, plugin: str, nlp: dict[str, Any], opts: dict[str, Any]) -> Any:
    """``casadi.nlpsol(name, plugin, nlp, opts)`` with its functions compiled to C and cached
    (``opts`` also generate the code, so that e.g. a ``hess_lag`` is part of it)."""
    reference = ca.nlpsol(name, plugin, nlp, opts)
    cc = _compiler()
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / f"{name}.c"
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            reference.generate_dependencies(source.name)
        finally:
            os.chdir(cwd)
        code = source.read_bytes()
        key = hashlib.sha256(code + cc.encode() + " ".join(COMPILER_FLAGS).encode()).hexdigest()
        target = cache_dir() / f"{name}-{key[:16]}.so"
        if not verified_library(target):
            target.parent.mkdir(parents=True, exist_ok=True)
            partial = target.with_suffix(f".{os.getpid()}.tmp")
            done = subprocess.run([cc, *COMPILER_FLAGS, str(source), "-o", str(partial)],
                                  capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise SolverError(f"codegen: compiling the MPC's NLP with {cc} failed:\n"
                                  f"{done.stderr[-2000:]}\nuse codegen=False", "compile error")
            record_library(partial)
            _hash_file(partial).replace(_hash_file(target))
            partial.replace(target)  # atomic: concurrent first uses never load a partial file
    return ca.nlpsol(name, plugin, str(target), opts)
