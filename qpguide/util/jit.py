"""One source for the closed-form laws' arithmetic, run by numba or by plain Python.

A function decorated with :func:`kernel` stays a plain Python function (called
from Python it runs as written) and numba compiles it, inlined, into any
compiled function that calls it. The laws' per-run arithmetic, the tasks and
the closed loop of ``simulate_batch`` are written so, once; :func:`compiled`
makes the compiled entry points that Python calls, and :func:`specialise`
binds the law a generic kernel calls (the batch loop is specialised per law,
so each law's code is inlined into its own loop).

Compilation follows IEEE arithmetic, so that the compiled and the plain runs
agree bit for bit: no ``fastmath`` (LLVM neither reorders sums nor contracts a
multiply and an add into a fused multiply-add), IEEE division
(``error_model="numpy"``: ``x / 0`` is ``inf``, not an exception), and the C
library's ``sin``, ``cos``, ``fmod`` and ``hypot``, which Python's ``math`` and
numpy call too.

The compiled code is cached on disk (numba's ``cache=True``). numba invalidates a
cached function when its own file changes, not when a function it inlines from
another file or a constant it freezes does; so every entry point is a closure whose
cell holds :func:`digest` of everything compiled into it (numba keys its cache by
the closure's contents), computed from the functions themselves: an edit of any
law, function or constant gives another key and a compile, never a stale load.
"""

from __future__ import annotations

import hashlib
import types
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

__all__ = ["kernel", "compiled", "specialise", "digest", "is_kernel", "loaded_from_cache"]

F = TypeVar("F", bound=Callable[..., Any])

_OPTIONS: dict[str, Any] = {"error_model": "numpy", "nogil": True}
"""What every compiled function is compiled with (module docstring)."""

_KERNELS: set[Any] = set()
"""The functions decorated with :func:`kernel` (and their specialised copies)."""

_INLINED: dict[Any, Any] = {}
"""Kernel -> its numba dispatcher, inlined into its callers (:func:`_dispatcher`)."""

_COMPILED: dict[Any, Any] = {}
_SPECIALISED: dict[tuple[Any, ...], Any] = {}


def kernel(fn: F) -> F:
    """Mark ``fn`` as compiled arithmetic: plain Python when called from Python, inlined
    by numba into the compiled functions that call it.

    ``fn`` may call only numba-compatible code: other kernels, ``math``, numpy
    on arrays and scalars; it reads module constants through its globals
    (:func:`digest` sees them).
    """
    _KERNELS.add(fn)
    return fn


def _compiled_globals(fn: Any) -> dict[str, Any]:
    """``fn``'s globals with every kernel it calls replaced by that kernel's dispatcher."""
    g = dict(fn.__globals__)
    for name, value in _callees(fn):
        if value in _KERNELS:
            g[name] = _dispatcher(value, inline=True)
    return g


def _dispatcher(fn: Any, inline: bool) -> Any:
    """numba's dispatcher of a copy of ``fn`` that calls the dispatchers of its kernels.

    The plain functions stay plain: the compiled world is a copy of them, made once
    (numba is imported on the first compile, not with the package).
    """
    key = (fn, inline)
    done = _INLINED.get(key)
    if done is not None:
        return done
    import numba

    code = fn.__code__
    copy = types.FunctionType(code, _compiled_globals(fn), code.co_name, fn.__defaults__,
                              fn.__closure__)
    copy.__qualname__ = fn.__qualname__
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
    """What compiling ``fn`` depends on, as a hex digest (module docstring).

    The bytecode of ``fn`` and of every kernel it reaches through its
    globals, and the values of the ``int``, ``float``, ``bool``, ``str``,
    ``tuple`` and array globals among them (numba freezes those into the
    machine code).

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
    """``fn`` with the globals named in ``bound`` replaced, also in the kernels it calls.

    A generic kernel (the batch loop, one run's command) calls its law by a
    global name (``law_command``); ``specialise(loop, law_command=sigma_command)``
    is that kernel calling ``sigma_command``. The copy is a kernel itself,
    plain Python when called from Python; copies are made once and reused.
    """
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
    code = fn.__code__
    copy = types.FunctionType(code, g, code.co_name, fn.__defaults__, fn.__closure__)
    suffix = ",".join(f"{v.__qualname__}" for _, v in sorted(bound.items()))
    copy.__qualname__ = f"{fn.__qualname__}[{suffix}]"
    copy.__doc__ = fn.__doc__
    kernel(copy)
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
    """``fn`` compiled by numba as an entry point for Python, cached on disk.

    One dispatcher per function (made once); its cache is keyed by
    :func:`digest` of ``fn`` (module docstring). Where numba finds no
    writable place for its cache (a read-only install without
    ``NUMBA_CACHE_DIR``), it is not cached: each process compiles.
    """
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
