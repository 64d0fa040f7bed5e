"""Validation of TOML tables into typed values, naming the file and the field.

Model files and study files are read with :func:`read_toml` and then taken
apart with :class:`Fields`, which refuses unknown keys (an ignored, misspelt
key silently changes results) and reports every problem as
``<file>: field '<path>': <problem> (<fix>)``.
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from qpguide import validate

__all__ = ["Fields", "read_toml", "read_toml_text", "check_tree", "MAX_DEPTH", "MAX_INT"]

E = TypeVar("E", bound=Exception)
T = TypeVar("T")

_MISSING = object()


MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest model or study file read [bytes]: the shipped ones are a few kB."""

MAX_DEPTH = 16
"""Deepest nesting of tables and arrays accepted in a file (the schemas need 4)."""

MAX_INT = 2**63 - 1
"""Largest integer magnitude accepted: TOML's own limit (64-bit signed)."""


def read_toml(path: str | Path, error: type[Exception]) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax problems into ``error``.

    Parameters
    ----------
    path : str or Path
        File to read.
    error : type
        Exception class raised on failure (``ModelError`` or ``StudyError``).
    """
    return read_toml_text(path, error)[0]


def read_toml_text(path: str | Path, error: type[Exception]) -> tuple[dict[str, Any], str]:
    """The parsed table and the text of a TOML file (:func:`read_toml`).

    This is the one place model and study files are read. Every problem is an
    ``error`` naming the file: not found, unreadable, not a file, larger than
    :data:`MAX_FILE_BYTES`, not UTF-8, not TOML, nested deeper than
    :data:`MAX_DEPTH`, or holding an integer beyond 64 bits.
    """
    p = Path(path)
    try:
        raw = p.read_bytes() if p.stat().st_size <= MAX_FILE_BYTES else None
    except FileNotFoundError:
        raise error(
            f"{p}: file not found (check the path; relative paths start at {Path.cwd()})"
        ) from None
    except IsADirectoryError:
        raise error(f"{p}: is a folder, not a file (give the path of a .toml file)") from None
    except OSError as exc:
        raise error(f"{p}: cannot be read: {exc.strerror or exc}") from None
    if raw is None:
        raise error(f"{p}: larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB, not a model or "
                    "study file (check the path)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise error(f"{p}: not UTF-8 text: byte 0x{raw[exc.start]:02x} at line {line} "
                    "(save the file as UTF-8)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {exc} (fix the syntax at that line)") from None
    except RecursionError:
        raise error(f"{p}: not valid TOML: arrays or tables nested too deeply (at most "
                    f"{MAX_DEPTH} levels)") from None
    check_tree(data, str(p), error)
    return data, text


def check_tree(data: Any, source: str, error: type[Exception]) -> None:
    """Raise ``error`` for nesting deeper than :data:`MAX_DEPTH` or integers beyond :data:`MAX_INT`.

    Run by :func:`read_toml_text` on every file; call it on values from
    elsewhere (command-line overrides) before they reach :class:`Fields`.
    """
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise error(f"{source}: field '{where}': nested more than {MAX_DEPTH} levels deep "
                        "(a model or study file needs a few; remove the extra brackets)")
        if isinstance(value, Mapping):
            for k, v in value.items():
                stack.append((v, f"{where}.{k}" if where else str(k), depth + 1))
        elif isinstance(value, list):
            for i, v in enumerate(value):
                stack.append((v, f"{where}[{i}]", depth + 1))
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_INT:
            raise error(f"{source}: field '{where}': integer {validate.show(value)} is beyond "
                        "the 64-bit range of TOML (give a plausible value; see the field's "
                        "range in the file format's documentation)")


class Fields:
    """Typed, exhaustive access to one TOML table.

    Parameters
    ----------
    table : Mapping
        The table to read.
    source : str
        File name, used as the prefix of every message.
    prefix : str
        Dotted path of this table inside the file (``""`` for the top level).
    error : type
        Exception class to raise.

    Notes
    -----
    Call :meth:`finish` after the last ``get``: it raises on any key that was
    not asked for, listing the keys that are allowed.
    """

    def __init__(
        self, table: Mapping[str, Any], source: str, prefix: str, error: type[Exception]
    ) -> None:
        if not isinstance(table, Mapping):
            where = prefix or "<top level>"
            raise error(f"{source}: field '{where}': must be a table, got {type(table).__name__}")
        self.table = table
        self.source = source
        self.prefix = prefix
        self.error = error
        self._seen: set[str] = set()
        self._asked: set[str] = set()  # keys asked about with has(): allowed, maybe absent

    def path(self, key: str) -> str:
        """Dotted path of ``key`` inside the file."""
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, problem: str, fix: str = "") -> Exception:
        """Build (not raise) the error for ``key``."""
        msg = f"{self.source}: field '{self.path(key)}': {problem}"
        if fix:
            msg += f" ({fix})"
        return self.error(msg)

    def has(self, key: str) -> bool:
        """Whether ``key`` is present; the key counts as allowed in error messages."""
        self._asked.add(key)
        return key in self.table

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        """The value as it is in the file, without type checks."""
        self._seen.add(key)
        if key not in self.table:
            if default is _MISSING:
                near = difflib.get_close_matches(key, [str(k) for k in self.table], n=1)
                hint = f"add it; the table has '{near[0]}', a misspelling?" if near else "add it"
                raise self.fail(key, "is missing", hint)
            return default
        return self.table[key]

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        unit: str = "",
        within: tuple[float, float] | None = None,
        fix: str = "",
        zero_ok: bool = False,
    ) -> float:
        """A finite real number (TOML integer or float).

        ``within=(lo, hi)``: its plausible range (:func:`qpguide.validate.within`),
        ``fix`` the hint given when it is outside, ``zero_ok`` accepts 0 besides.
        """
        v = self.raw(key, default)
        return self.check_number(key, v, positive=positive, nonnegative=nonnegative, unit=unit,
                                 within=within, fix=fix, zero_ok=zero_ok)

    def check_number(self, key: str, v: Any, *, positive: bool = False,
                     nonnegative: bool = False, unit: str = "",
                     within: tuple[float, float] | None = None, fix: str = "",
                     zero_ok: bool = False) -> float:
        """Check that ``v``, the value of ``key``, is a finite number (and > 0 or >= 0)."""
        name = f"{self.source}: field '{self.path(key)}'"
        if within is not None:
            return validate.within(name, v, within[0], within[1], unit=unit, error=self.error,
                                   fix=fix, zero_ok=zero_ok)
        if positive:
            return validate.positive(name, v, unit, error=self.error, fix="use a positive value")
        if nonnegative:
            return validate.nonnegative(name, v, unit, error=self.error,
                                        fix="use a non-negative value")
        return validate.number(name, v, unit=unit, error=self.error)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None,
                maximum: int | None = None, fix: str = "") -> int:
        """A TOML integer in ``[minimum, maximum]``."""
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"must be an integer, got {_short(v)}", fix)
        if minimum is not None and v < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {validate.show(v)}", fix)
        if maximum is not None and v > maximum:
            raise self.fail(key, f"{validate.show(v)} is outside {minimum}..{maximum}",
                            f"fix: {fix}" if fix else "")
        return v

    def string(self, key: str, default: Any = _MISSING, *, choices: tuple[str, ...] = ()) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string, got {_short(v)}")
        if choices and v not in choices:
            raise self.fail(key, f"unknown value {_short(v)}", f"use one of {', '.join(choices)}")
        return v

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false, got {_short(v)}")
        return v

    def vector(
        self, key: str, length: int, default: Any = _MISSING, *, unit: str = "",
        within: tuple[float, float] | None = None, fix: str = "",
    ) -> tuple[float, ...]:
        """A fixed-length array of finite numbers (each in ``within`` if given)."""
        v = self.raw(key, default)
        if not isinstance(v, list | tuple) or len(v) != length:
            raise self.fail(key, f"must be an array of {length} numbers{_u(unit)}, got "
                            f"{_short(v)}")
        units = unit.split(", ") if ", " in unit else [unit] * length
        return tuple(
            self.check_number(f"{key}[{i}]", x, unit=units[i] if len(units) == length else unit,
                              within=within, fix=fix)
            for i, x in enumerate(v)
        )

    def string_list(self, key: str, default: Any = _MISSING) -> list[str]:
        v = self.raw(key, default)
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
            raise self.fail(key, f"must be a string or an array of strings, got {_short(v)}")
        return list(v)

    def table_list(self, key: str, default: Any = _MISSING) -> list[Fields]:
        """An array of tables (``[[key]]``), each wrapped as :class:`Fields`."""
        v = self.raw(key, default)
        if isinstance(v, Mapping):
            v = [v]
        if not isinstance(v, list):
            raise self.fail(key, f"must be an array of tables ([[{key}]]), got {_short(v)}")
        return [Fields(t, self.source, f"{self.path(key)}[{i}]", self.error)
                for i, t in enumerate(v)]

    def sub(self, key: str, default: Any = _MISSING) -> Fields:
        """A nested table (``[key]``)."""
        v = self.raw(key, default)
        return Fields(v, self.source, self.path(key), self.error)

    def finish(self) -> None:
        """Raise on every key of the table that no ``get`` asked for."""
        unknown = sorted(set(self.table) - self._seen)
        if unknown:
            allowed = sorted(self._seen | self._asked)
            near = difflib.get_close_matches(unknown[0], allowed, n=1)
            hint = f"did you mean '{near[0]}'? " if near else ""
            raise self.fail(
                unknown[0],
                "unknown key",
                f"{hint}keys allowed here: {', '.join(allowed) or 'none'}",
            )


def _u(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def _short(v: Any, limit: int = 80) -> str:
    """``repr(v)`` cut to ``limit`` characters (a mutated file may hold a huge value)."""
    r = validate.show(v)
    return r if len(r) <= limit else r[:limit] + "..."


def apply(f: Callable[[], T], source: str, error: type[Exception]) -> T:
    """Run ``f``, prefixing any ``error`` it raises with ``source`` if missing."""
    try:
        return f()
    except error as exc:
        msg = str(exc)
        if not msg.startswith(source):
            raise error(f"{source}: {msg}") from None
        raise
