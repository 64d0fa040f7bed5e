"""Validation of option values: one implementation of "finite and > 0" and its relatives.

Every check raises an error of the given class (default
:class:`~qpguide.errors.OptionError`) reading ``<name>: must be <condition>
[<unit>], got <value>`` and, where given, a hint on the fix. Booleans are not
numbers here (``c1 = true`` is refused, not read as 1).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.errors import OptionError

__all__ = ["number", "positive", "nonnegative", "fraction", "integer", "choice", "per_wheel",
           "boolean", "whole_multiple", "within", "show"]


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def _fail(error: type[Exception], name: str, condition: str, unit: str, value: Any,
          fix: str) -> Exception:
    shown = show(value)
    shown = shown if len(shown) <= 80 else shown[:80] + "..."
    msg = f"{name}: must be {condition}{_unit(unit)}, got {shown}"
    return error(msg + (f" ({fix})" if fix else ""))


def _real(value: Any) -> float | None:
    """``value`` as a float if it is a real number (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer beyond the float range
        return math.inf if str(value)[0] != "-" else -math.inf


def number(name: str, value: Any, *, unit: str = "", lo: float = -math.inf,
           hi: float = math.inf, lo_open: bool = False, hi_open: bool = False,
           error: type[Exception] = OptionError, fix: str = "") -> float:
    """A finite real number in ``[lo, hi]`` (an end is excluded with ``lo_open``/``hi_open``).

    ``name`` (the option or field) starts the message, ``unit`` is shown in it,
    ``fix`` is appended as a hint, and ``error`` is the class raised.
    """
    if math.isfinite(lo) and math.isfinite(hi):
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        cond = f"a finite number in {left}{lo:g}, {hi:g}{right}"
    elif math.isfinite(lo):
        cond = f"finite and {'>' if lo_open else '>='} {lo:g}"
    elif math.isfinite(hi):
        cond = f"finite and {'<' if hi_open else '<='} {hi:g}"
    else:
        cond = "finite"
    x = _real(value)
    if x is None:
        raise _fail(error, name, "a number" if cond == "finite" else f"a number, {cond}", unit,
                    value, fix)
    below = x <= lo if lo_open else x < lo
    above = x >= hi if hi_open else x > hi
    if not math.isfinite(x) or below or above:
        raise _fail(error, name, cond, unit, value, fix)
    return x


def show(value: Any) -> str:
    """``value`` for a message: ``5e-324``, ``1000000000000``, ``about 1e400`` for huge ints."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**16:
        exponent = int((abs(value).bit_length() - 1) * math.log10(2))
        return f"{'-' if value < 0 else ''}about 1e{exponent}"
    return repr(value)


def within(name: str, value: Any, lo: float, hi: float, *, unit: str = "",
           error: type[Exception] = OptionError, fix: str = "", zero_ok: bool = False) -> float:
    """A finite number in the plausible range ``[lo, hi]`` (``0`` too if ``zero_ok``).

    A value of the wrong sign gets the message of :func:`positive` or
    :func:`nonnegative`, one outside the range ``<name>: <value> <unit> is outside
    <lo>..<hi> <unit> (fix: <fix>)`` (unit ``"-"`` not shown); parameters as for
    :func:`number`.
    """
    if lo > 0 and not zero_ok:
        x = positive(name, value, unit, error=error, fix=fix)
    elif lo >= 0:
        x = nonnegative(name, value, unit, error=error, fix=fix)
    else:
        x = number(name, value, unit=unit, error=error, fix=fix)
    if zero_ok and x == 0.0:
        return x
    if not lo <= x <= hi:
        u = f" {unit}" if unit and unit != "-" else ""
        shown = show(value) if isinstance(value, numbers.Integral) else repr(x)
        also = " or 0" if zero_ok else ""
        msg = f"{name}: {shown}{u} is outside {lo:g}..{hi:g}{u}{also}"
        raise error(msg + (f" (fix: {fix})" if fix else ""))
    return x


def positive(name: str, value: Any, unit: str = "", *,
             error: type[Exception] = OptionError, fix: str = "") -> float:
    """A finite number > 0."""
    return number(name, value, unit=unit, lo=0.0, lo_open=True, error=error, fix=fix)


def nonnegative(name: str, value: Any, unit: str = "", *,
                error: type[Exception] = OptionError, fix: str = "") -> float:
    """A finite number >= 0."""
    return number(name, value, unit=unit, lo=0.0, error=error, fix=fix)


def fraction(name: str, value: Any, *, error: type[Exception] = OptionError,
             fix: str = "") -> float:
    """A number in ``(0, 1]``."""
    return number(name, value, lo=0.0, hi=1.0, lo_open=True, error=error, fix=fix)


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None,
            error: type[Exception] = OptionError, fix: str = "") -> int:
    """A whole number (an ``int``, or a float with an integral value) within the bounds."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not ok and isinstance(value, float) and math.isfinite(value) and value.is_integer():
        ok = True
    cond = "an integer"
    if minimum is not None:
        cond += f" >= {minimum}"
    if maximum is not None:
        cond += f" <= {maximum}" if minimum is None else f" and <= {maximum}"
    if not ok:
        raise _fail(error, name, cond, "", value, fix)
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        raise _fail(error, name, cond, "", value, fix)
    return v


def whole_multiple(total: float, step: float, *, tol: float, minimum: int = 0) -> int | None:
    """``n = round(total / step)`` if ``n >= minimum`` and ``|n step - total| <= tol``
    (finite values, ``step > 0``), else ``None``: the caller raises its own error."""
    n = round(total / step)
    if n < minimum or abs(n * step - total) > tol:
        return None
    return n


def boolean(name: str, value: Any, *, error: type[Exception] = OptionError) -> bool:
    """``True`` or ``False`` (numpy booleans too); strings such as ``"no"`` are refused."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise _fail(error, name, "true or false", "", value, "")


def choice(name: str, value: Any, choices: Iterable[str], *,
           error: type[Exception] = OptionError) -> str:
    """One of ``choices``."""
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise error(f"{name}: unknown value {value!r}; use one of {', '.join(options)}")
    return value


def per_wheel(name: str, value: Any, n: int, *, unit: str = "", lo: float = -math.inf,
              hi: float = math.inf, lo_open: bool = False, allow_inf: bool = False,
              error: type[Exception] = OptionError) -> NDArray[np.float64]:
    """One number for every wheel, or ``n`` numbers; returned as an ``(n,)`` array.

    ``allow_inf``: ``+inf`` is accepted (a limit that does not bind).
    """
    arr = np.asarray(value, dtype=object)
    if arr.ndim == 0:
        items = [value] * n
    elif arr.ndim == 1 and arr.size == n:
        items = list(value)
    else:
        raise error(f"{name}: must be one number or {n} numbers (one per wheel)"
                    f"{_unit(unit)}, got {value!r}")
    out = np.empty(n)
    for h, v in enumerate(items):
        label = name if arr.ndim == 0 else f"{name}[{h}]"
        x = _real(v)
        if allow_inf and x == math.inf:
            out[h] = math.inf
            continue
        out[h] = number(label, v, unit=unit, lo=lo, hi=hi, lo_open=lo_open, error=error)
    return out
