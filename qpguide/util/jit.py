"""One source for the closed-form laws' arithmetic, run by numba or by plain Python.

A :func:`kernel` stays a plain Python function and is inlined by numba into the compiled
functions that call it; :func:`compiled` makes the entry points Python calls and
:func:`specialise` binds the law a generic kernel calls. Compilation keeps IEEE
arithmetic (no ``fastmath``, ``error_model="numpy"``), so compiled and plain runs agree
bit for bit. numba's disk cache does not see edits of inlined functions or frozen
constants, so each entry point is a closure whose cell holds :func:`digest` of
everything compiled into it (numba keys its cache by it): an edit gives a compile,
never a stale load.
"""

from __future__ import annotations

import hashlib
import types
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

__all__ = ["kernel", "compiled", "specialise", "digest", "is_kernel", "loaded_from_cache"]

F = TypeVar("F", bound=Callable[..., Any])

_OPTIONS: dict[str, Any] = {"error_model": "numpy", "nogil": True}
_KERNELS: set[Any] = set()
_INLINED: dict[Any, Any] = {}

_COMPILED: dict[Any, Any] = {}
_SPECIALISED: dict[tuple[Any, ...], Any] = {}


def kernel(fn: F) -> F:
    """Mark ``fn`` as compiled arithmetic (module docstring); it may call only other
    kernels, ``math`` and numpy, and reads module constants through its globals."""
    _KERNELS.add(fn)
    return fn


def _copy(fn: Any, g: dict[str, Any], qualname: str) -> Any:
    """A copy of the function ``fn`` that reads the globals ``g``."""
    code = fn.__code__
    copy = types.FunctionType(code, g, code.co_name, fn.__defaults__, fn.__closure__)
    copy.__qualname__ = qualname
    copy.__doc__ = fn.__doc__
    return copy


def _dispatcher(fn: Any, inline: bool) -> Any:
    """numba's dispatcher of a copy of ``fn`` that calls the dispatchers of its kernels
    (made once; the plain functions stay plain)."""
    key = (fn, inline)
    done = _INLINED.get(key)
    if done is not None:
        return done
    import numba

    g = dict(fn.__globals__)
    for name, value in _callees(fn):
        if value in _KERNELS:
            g[name] = _dispatcher(value, inline=True)
    copy = _copy(fn, g, fn.__qualname__)
    options: dict[str, Any] = {**_OPTIONS, "inline": "always" if inline else "never"}
    done = numba.njit(**options)(copy)
    _INLINED[key] = done
    return done


def is_kernel(fn: Any) -> bool:
    """Whether ``fn`` was decorated with :func:`kernel`."""
    return fn in _KERNELS


def _names(code: types.CodeType) -> Iterator[str]:
    """The global names ``code`` and the code nested in it refer to."""
    yield from code.co_names
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _names(const)


def _callees(fn: Any) -> Iterator[tuple[str, Any]]:
    """``(name, value)`` of the globals ``fn`` refers to."""
    g = fn.__globals__
    for name in dict.fromkeys(_names(fn.__code__)):
        if name in g:
            yield name, g[name]


def _frozen(fn: Any) -> Iterator[tuple[str, Any]]:
    """``(name, value)`` of the globals and closure variables ``fn`` refers to."""
    yield from _callees(fn)
    cells = fn.__closure__ or ()
    yield from zip(fn.__code__.co_freevars, (c.cell_contents for c in cells), strict=True)


def _hash_code(h: Any, code: types.CodeType) -> None:
    """Bytecode, names and constants of ``code`` and of the code nested in it (not
    ``marshal.dumps``, whose output depends on reference counts)."""
    h.update(code.co_code)
    h.update(repr((code.co_names, code.co_freevars, code.co_argcount)).encode())
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            _hash_code(h, const)
        else:
            h.update(repr(const).encode())


def digest(fn: Callable[..., Any]) -> str:
    """What compiling ``fn`` depends on, as a hex digest: the bytecode of ``fn`` and of the
    kernels it reaches, and the scalar, tuple and array globals numba freezes.

    Raises
    ------
    TypeError
        ``fn`` or a kernel it reaches calls a Python function that is not a
        kernel (numba could not compile it either).
    """
    h = hashlib.sha256()
    seen: set[int] = set()

    def visit(f: Any) -> None:
        if id(f) in seen:
            return
        seen.add(id(f))
        h.update(f"{f.__module__}.{f.__qualname__}".encode())
        _hash_code(h, f.__code__)
        for name, value in _frozen(f):
            if value in _KERNELS:
                visit(value)
            elif isinstance(value, bool | int | float | str | tuple):
                h.update(f"{name}={value!r};".encode())
            elif hasattr(value, "tobytes") and hasattr(value, "dtype"):  # a frozen array
                h.update(f"{name}={value.dtype}{getattr(value, 'shape', ())};".encode())
                h.update(value.tobytes())
            elif isinstance(value, types.FunctionType):
                raise TypeError(f"{f.__qualname__} calls {name}, which is not a kernel: "
                                "decorate it with qpguide.util.jit.kernel")

    visit(fn)
    return h.hexdigest()


def _uses(fn: Any, names: frozenset[str], seen: set[int] | None = None) -> bool:
    """Whether ``fn`` or a kernel it reaches refers to one of ``names``."""
    seen = set() if seen is None else seen
    if id(fn) in seen:
        return False
    seen.add(id(fn))
    for name, value in _callees(fn):
        if name in names or (value in _KERNELS and _uses(value, names, seen)):
            return True
    return False


def specialise(fn: Any, **bound: Callable[..., Any]) -> Any:
    """``fn`` with the globals named in ``bound`` replaced, also in the kernels it calls:
    ``specialise(loop, law_command=sigma_command)`` is ``loop`` calling ``sigma_command``.
    The copy is a kernel itself, made once."""
    key = (fn, *sorted((name, id(v)) for name, v in bound.items()))
    done = _SPECIALISED.get(key)
    if done is not None:
        return done
    names = frozenset(bound)
    g = dict(fn.__globals__)
    for name, value in _callees(fn):
        if name in names:
            g[name] = bound[name]
        elif value in _KERNELS and _uses(value, names):
            g[name] = specialise(value, **bound)
    suffix = ",".join(f"{v.__qualname__}" for _, v in sorted(bound.items()))
    copy = kernel(_copy(fn, g, f"{fn.__qualname__}[{suffix}]"))
    _SPECIALISED[key] = copy
    return copy


def _entry_template() -> Callable[..., Any]:
    source_digest = ""

    def entry(*args: Any) -> Any:
        if source_digest == "":  # (always false: the digest is there to key numba's cache)
            return _target(*args)  # type: ignore[name-defined]  # noqa: F821
        return _target(*args)  # type: ignore[name-defined]  # noqa: F821

    return entry


_TEMPLATE = _entry_template()


def compiled(fn: Any) -> Any:
    """``fn`` compiled by numba as an entry point for Python (made once), cached on disk
    under :func:`digest` of ``fn`` where numba finds a writable place for its cache."""
    done = _COMPILED.get(fn)
    if done is not None:
        return done
    import numba

    target = _dispatcher(fn, inline=False)
    code = _TEMPLATE.__code__
    g = {"_target": target, "__name__": __name__}
    entry = types.FunctionType(code, g, fn.__name__, None, (types.CellType(digest(fn)),))
    # numba names its cache index after the entry's qualname: one index per kernel, never
    # shared by two kernels, whose concurrent first compiles could then swap their entries.
    entry.__qualname__ = f"{fn.__module__}.{fn.__qualname__}"
    entry.__doc__ = fn.__doc__
    try:
        dispatcher = numba.njit(cache=True, **_OPTIONS)(entry)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        dispatcher = numba.njit(cache=False, **_OPTIONS)(entry)
    _COMPILED[fn] = dispatcher
    return dispatcher


def loaded_from_cache(fn: Callable[..., Any]) -> bool:
    """Whether this process loaded :func:`compiled` ``fn`` from numba's disk cache."""
    stats: Any = getattr(_COMPILED.get(fn), "stats", None)
    return stats is not None and sum(stats.cache_hits.values()) > 0
