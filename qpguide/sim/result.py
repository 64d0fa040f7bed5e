"""The result of one closed-loop simulation: time series only, no controller objects.

Reporting reads this type and nothing else (graphics read only data).
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

__all__ = ["SimResult", "COMPACT_FORMAT", "FIXED_BITS", "DECIMATED_INSTANTS"]

DECIMATED_INSTANTS = 301
"""Instants a decimated run keeps at most (:meth:`SimResult.decimated`): 0.1 s steps over
30 s."""

_STATE_ARRAYS = frozenset({"t", "pose", "ref_r", "ref_rdot", "ref_phi", "ref_phidot", "e_r",
                           "e_phi"})
"""The arrays sampled at the ``K + 1`` instants (the others have ``K`` rows)."""

Array = NDArray[np.float64]


@dataclass
class SimResult:
    """Time series of one run.

    States are sampled at the guidance instants ``t_k = k dt``, ``k = 0..K``;
    commands are held over ``[t_k, t_{k+1})`` and have ``K`` rows.

    Attributes
    ----------
    t : (K+1,) array
        Time [s].
    pose : (K+1, 3) array
        ``(x, y, phi)`` [m, m, rad]; ``phi`` is not wrapped.
    ref_r, ref_rdot : (K+1, 2) arrays
        Reference position [m] and velocity [m/s].
    ref_phi, ref_phidot : (K+1,) arrays
        Reference heading [rad] and rate [rad/s].
    e_r : (K+1,) array
        ``|r_d - r|`` [m].
    e_phi : (K+1,) array
        ``phi_d - phi`` wrapped to ``(-pi, pi]`` [rad].
    qdot_cmd : (K, N) array
        Commanded wheel speeds [rad/s].
    qdot : (K, N) array
        Wheel speeds realised by the plant (kinematic: ``J J^+ qdot_cmd``; motor-driven:
        the value at ``t_{k+1}``).
    twist : (K, 3) array
        Realised body twist ``(vx, vy, w)`` [m/s, m/s, rad/s].
    weights, capacities : (K, n_tasks) arrays
        Task weights and capacities per step (NaN where undefined).
    saturated : (K,) bool array
        The controller limited the command on this step.
    solve_time : (K,) array
        Wall time of each ``command`` call [s].
    qdot_max : (N,) array
        Wheel limits [rad/s].
    task_names : list of str
        Task order of ``weights`` and ``capacities``.
    fallbacks : int
        Solver fallbacks counted by the controller over the run.
    meta : dict
        Robot, controller, priority, plant, ``dt`` and options (JSON-able).
    signals : dict of str to array
        Plant-specific series (:mod:`qpguide.sim.plants`).
    """

    t: Array
    pose: Array
    ref_r: Array
    ref_rdot: Array
    ref_phi: Array
    ref_phidot: Array
    e_r: Array
    e_phi: Array
    qdot_cmd: Array
    qdot: Array
    twist: Array
    weights: Array
    capacities: Array
    saturated: NDArray[np.bool_]
    solve_time: Array
    qdot_max: Array
    task_names: list[str]
    fallbacks: int = 0
    meta: dict[str, Any] = field(default_factory=dict)
    signals: dict[str, Array] = field(default_factory=dict)

    ARRAYS = ("t", "pose", "ref_r", "ref_rdot", "ref_phi", "ref_phidot", "e_r", "e_phi",
               "qdot_cmd", "qdot", "twist", "weights", "capacities", "saturated",
               "solve_time", "qdot_max")

    @property
    def dt(self) -> float:
        """Guidance period [s] (of the stored samples: ``decimation`` periods when decimated)."""
        return float(self.t[1] - self.t[0])

    def decimated(self, max_instants: int = DECIMATED_INSTANTS) -> SimResult:
        """This run at every ``m``-th guidance instant, at most ``max_instants`` (>= 3).

        ``m = ceil(K / (max_instants - 1))``; the instants ``0, m, 2m, ...`` and the last
        are kept with the commands held from them (sampled, not averaged).
        ``meta["decimation"]`` is ``m`` (1: kept whole).
        """
        if max_instants < 3:
            raise ValueError(f"max_instants: must be at least 3, got {max_instants}")
        K = self.qdot_cmd.shape[0]
        if K + 1 <= max_instants:
            return dataclasses.replace(self, meta={**self.meta, "decimation": 1})
        m = -(-K // (max_instants - 1))
        states = np.arange(0, K + 1, m)
        if states[-1] != K:
            states = np.append(states, K)
        rows = states[:-1]
        kw = {k: (getattr(self, k)[states] if k in _STATE_ARRAYS else getattr(self, k)[rows])
              for k in self.ARRAYS if k != "qdot_max"}
        signals = {k: v[rows] if v.shape[:1] == (K,) else v[states] if v.shape[:1] == (K + 1,)
                   else v for k, v in self.signals.items()}
        return SimResult(**kw, qdot_max=self.qdot_max, task_names=list(self.task_names),
                         fallbacks=self.fallbacks, meta={**self.meta, "decimation": int(m)},
                         signals=signals)

    def to_npz(self, path: str | Path | BinaryIO, *, compact: bool = False) -> None:
        """Write to ``path`` (a file name or a binary file object; ``.npz``, no pickles; not
        atomic).

        ``compact=False``: every array as it is, one ``.npy`` entry each; ``True``: the
        compact format of the results folders (:data:`COMPACT_FORMAT`,
        ``docs/user-guide/storage.md``). :meth:`from_npz` reads both.
        """
        if compact:
            arrays = _compact_arrays(self)
        else:
            arrays = {k: getattr(self, k) for k in self.ARRAYS}
            arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
            arrays["header_json"] = _header(self)
        if isinstance(path, (str, Path)):
            with open(path, "wb") as f:
                _save(f, arrays, compact)
        else:
            _save(path, arrays, compact)

    @classmethod
    def from_npz(cls, path: str | Path | BinaryIO) -> SimResult:
        """Read a file written by :meth:`to_npz` (plain, or compact of :data:`COMPACT_FORMAT`).

        Raises
        ------
        ValueError
            Not a readable SimResult ``.npz`` (damaged, truncated, malformed), or compact
            of another format version; the message names the file.
        OSError
            The file cannot be opened.
        """
        name = path if isinstance(path, (str, Path)) else getattr(path, "name", "<file>")
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(bytes(z["header_json"]).decode())
                if "storage" in header:
                    kw, signals = _decode_compact(header["storage"], z["payload"], name)
                else:
                    kw = {k: z[k] for k in cls.ARRAYS}
                    signals = {k[len("signal__"):]: z[k] for k in z.files
                               if k.startswith("signal__")}
            return cls(**kw, task_names=list(header["task_names"]),
                       fallbacks=int(header["fallbacks"]), meta=dict(header["meta"]),
                       signals=signals)
        except (FileNotFoundError, PermissionError, IsADirectoryError, _NewerFormatError):
            raise  # cannot be opened, or another format: not damage, and named already
        except (ValueError, KeyError, TypeError, IndexError, AttributeError, EOFError,
                zipfile.BadZipFile, zlib.error, OSError) as exc:
            raise ValueError(f"{name}: not a readable SimResult file ({type(exc).__name__}: "
                             f"{exc}); it is damaged or truncated (rerun the study to "
                             "recompute it)") from None


# ---------------------------------------------------------------- the compact format

COMPACT_FORMAT = 2
"""Version of the compact ``.npz`` format written by ``to_npz(compact=True)``."""

ZLIB_LEVEL = 3
"""zlib level of the compact payload: a few percent larger than level 9, several times
faster."""

FIXED_BITS = 24
"""Significant bits of a ``fixed`` column: float32's, at the column's largest magnitude."""

_EXACT = ("t", "e_r", "e_phi")
"""Kept bit-exact (float64): the metrics and the report's error plots threshold them."""

_FLOAT32 = ("weights", "capacities")
"""float32, with zero, sign and NaN kept exactly (the report masks ``w == 0 & c > 0``)."""

_RAW = ("saturated", "qdot_max")
"""Stored as they are (bool; the wheel limits in float64)."""


def _save(f: BinaryIO, arrays: dict[str, Any], compact: bool) -> None:
    if compact:  # the payload is compressed already: stored as it is
        np.savez(f, **arrays)
    else:
        np.savez_compressed(f, **arrays)


def _header(res: SimResult, **more: Any) -> NDArray[np.uint8]:
    """The ``header_json`` entry: the non-array fields of ``res`` (and ``more``) as JSON."""
    header = {"task_names": res.task_names, "fallbacks": res.fallbacks, "meta": res.meta,
              **more}
    return np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)


def _shuffle(v: NDArray[Any]) -> bytes:
    """Bytes of ``v`` grouped by significance (byte 0 of every value, then byte 1, ...)."""
    n = v.dtype.itemsize
    return np.ascontiguousarray(v).view(np.uint8).reshape(-1, n).T.tobytes()


def _unshuffle(b: bytes, dtype: Any, count: int) -> NDArray[Any]:
    n = np.dtype(dtype).itemsize
    return np.frombuffer(b, dtype=np.uint8).reshape(n, count).T.copy().view(dtype).ravel()


def _columns(a: NDArray[Any]) -> NDArray[Any]:
    """``a`` as (columns, samples): time runs along the last axis."""
    return np.ascontiguousarray(a.reshape(a.shape[0], -1).T)


def _delta(v: NDArray[Any], order: int) -> NDArray[Any]:
    """``order``-fold differences along the last axis, first values kept (wrapping ints)."""
    v = v.copy()
    for _ in range(order):
        v[:, 1:] = v[:, 1:] - v[:, :-1]
    return v


def _undelta(v: NDArray[Any], order: int) -> NDArray[Any]:
    for _ in range(order):
        v = np.cumsum(v, axis=1, dtype=v.dtype)
    return v


def _narrowest(u: NDArray[np.uint64]) -> NDArray[Any]:
    top = int(u.max()) if u.size else 0
    for dt in (np.uint8, np.uint16, np.uint32):
        if top <= np.iinfo(dt).max:
            return u.astype(dt)
    return u


def _encode_bits(entry: dict[str, Any], a: NDArray[Any], dtype: Any, order: int
                 ) -> tuple[dict[str, Any], bytes]:
    """Lossless: the bit patterns of ``a`` (as ``dtype``), differenced along time."""
    single = np.dtype(dtype).itemsize == 4
    v = _delta(_columns(a.astype(dtype)).view(np.uint32 if single else np.uint64), order)
    return {**entry, "codec": "float32" if single else "float64", "order": order}, _shuffle(v)


def _decode_bits(info: dict[str, Any], b: bytes, dtype: Any, shape: tuple[int, ...]
                 ) -> NDArray[Any]:
    uint = np.uint32 if np.dtype(dtype).itemsize == 4 else np.uint64
    n = int(np.prod(shape))
    ncol = n // shape[0] if shape[0] else 0
    v = _unshuffle(b, uint, n).reshape(ncol, shape[0])
    v = _undelta(v, int(info["order"]))
    return np.ascontiguousarray(v.view(dtype).T).reshape(shape)


def _encode_fixed(a: NDArray[np.float64]) -> tuple[dict[str, Any], bytes] | None:
    """Integer multiples of a power of two per column, rounded toward zero.

    The step of a column is ``2**(floor(log2 max|x|) + 1 - FIXED_BITS)``: the error is
    below one step and a stored value is never larger in magnitude than the computed one
    (bounds such as ``|qdot_cmd| <= qdot_max`` still hold). ``None`` for arrays with
    non-finite values.
    """
    cols = _columns(a)
    if not np.all(np.isfinite(cols)):
        return None
    peak = np.max(np.abs(cols), axis=1) if cols.shape[1] else np.zeros(cols.shape[0])
    # A column of subnormal values takes the smallest subnormal as its step (exact).
    exps = [max(int(np.frexp(p)[1]) - FIXED_BITS, -1074) if p > 0 else 0 for p in peak]
    steps = np.ldexp(1.0, np.array(exps, dtype=np.int64))[:, None]
    q = np.trunc(cols / steps).astype(np.int64)
    d = _delta(q, 3)
    zigzag = ((d << 1) ^ (d >> 63)).view(np.uint64)
    packed = _narrowest(zigzag)
    return {"exponents": exps, "int": packed.dtype.str}, _shuffle(packed)


def _decode_fixed(info: dict[str, Any], b: bytes, shape: tuple[int, ...]) -> NDArray[np.float64]:
    n = int(np.prod(shape))
    ncol = n // shape[0] if shape[0] else 0
    u = _unshuffle(b, np.dtype(info["int"]), n).astype(np.uint64).reshape(ncol, shape[0])
    d = (u >> np.uint64(1)).view(np.int64) ^ -(u & np.uint64(1)).view(np.int64)
    q = _undelta(d, 3)
    steps = np.ldexp(1.0, np.array(info["exponents"], dtype=np.int64))[:, None]
    return np.ascontiguousarray((q * steps).T).reshape(shape)


def _float32_keeps_pattern(a: NDArray[np.float64]) -> bool:
    """float32 keeps where ``a`` is zero, its signs and its NaNs (and overflows nothing)."""
    b = a.astype(np.float32)
    with np.errstate(invalid="ignore"):
        return bool(np.array_equal(a == 0, b == 0) and np.array_equal(a > 0, b > 0)
                    and np.array_equal(a < 0, b < 0)
                    and np.array_equal(np.isnan(a), np.isnan(b))
                    and np.array_equal(np.isinf(a), np.isinf(b)))


def _encode(name: str, a: NDArray[Any], meta: dict[str, Any]) -> tuple[dict[str, Any], bytes]:
    """The codec of one array (``docs/user-guide/storage.md`` lists them)."""
    a = np.asarray(a)
    entry: dict[str, Any] = {"shape": list(a.shape), "dtype": a.dtype.str}
    if name == "t":
        dt = meta.get("dt")
        if (isinstance(dt, float) and a.ndim == 1
                and np.array_equal(a, np.arange(a.shape[0], dtype=float) * dt)):
            return {**entry, "codec": "arange", "dt": dt}, b""
    if name == "solve_time" and a.size and np.all(np.isfinite(a)) and np.all(a >= 0) \
            and float(a.max()) < 1e9:
        ns = np.round(a * 1e9).astype(np.uint64)
        return {**entry, "codec": "nanoseconds", "int": _narrowest(ns).dtype.str}, \
            _shuffle(_narrowest(ns))
    if a.dtype != np.float64 or a.ndim == 0 or a.shape[0] < 4 or name in _RAW:
        return {**entry, "codec": "raw"}, a.tobytes()
    if name in _EXACT or (name in _FLOAT32 and not _float32_keeps_pattern(a)):
        return _encode_bits(entry, a, np.float64, 3)
    fixed = None if name in _FLOAT32 else _encode_fixed(a)
    if fixed is not None:
        return {**entry, "codec": "fixed", **fixed[0]}, fixed[1]
    return _encode_bits(entry, a, np.float32, 2)


def _decode(entry: dict[str, Any], b: bytes) -> NDArray[Any]:
    shape = tuple(int(n) for n in entry["shape"])
    dtype = np.dtype(entry["dtype"])
    codec = entry["codec"]
    if codec == "arange":
        return np.arange(shape[0], dtype=float) * float(entry["dt"])
    if codec == "raw":
        return np.frombuffer(b, dtype=dtype).reshape(shape).copy()
    if codec == "nanoseconds":
        ns = _unshuffle(b, np.dtype(entry["int"]), int(np.prod(shape)))
        return (ns.astype(np.float64) / 1e9).reshape(shape)
    if codec == "float64":
        return _decode_bits(entry, b, np.float64, shape)
    if codec == "float32":
        return _decode_bits(entry, b, np.float32, shape).astype(np.float64)
    if codec == "fixed":
        return _decode_fixed(entry, b, shape)
    raise ValueError(f"unknown codec {codec!r}")


def _compact_arrays(res: SimResult) -> dict[str, NDArray[Any]]:
    """The entries of a compact ``.npz``: ``header_json`` and one zlib-compressed ``payload``."""
    chunks: list[bytes] = []
    index: dict[str, Any] = {}
    offset = 0
    named = [(k, getattr(res, k)) for k in res.ARRAYS]
    named += [(f"signal__{k}", v) for k, v in res.signals.items()]
    for name, a in named:
        entry, data = _encode(name, a, res.meta)
        blob = zlib.compress(data, ZLIB_LEVEL) if data else b""
        entry.update(offset=offset, length=len(blob))
        index[name] = entry
        chunks.append(blob)
        offset += len(blob)
    storage = {"format": COMPACT_FORMAT, "arrays": index}
    return {"header_json": _header(res, storage=storage),
            "payload": np.frombuffer(b"".join(chunks), dtype=np.uint8)}


class _NewerFormatError(ValueError):
    """A compact file of another format version (:meth:`SimResult.from_npz` passes it on)."""


def _inflate(blob: bytes, limit: int, name: str) -> bytes:
    """``zlib.decompress(blob)``, refused once it yields more than ``limit`` bytes."""
    d = zlib.decompressobj()
    out = d.decompress(blob, limit + 1)
    if len(out) <= limit and not d.unconsumed_tail:
        out += d.flush()
    if len(out) > limit or d.unconsumed_tail:
        raise ValueError(f"array {name!r} inflates to more than the {limit} bytes its shape "
                         "declares")
    return out


def _decode_compact(storage: dict[str, Any], payload: NDArray[np.uint8], path: Any
                    ) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    fmt = storage.get("format")
    if fmt != COMPACT_FORMAT:
        newer = isinstance(fmt, int) and fmt > COMPACT_FORMAT
        raise _NewerFormatError(f"{path}: compact SimResult file of format {fmt!r}, "
                                f"{'newer' if newer else 'older'} than this qpguide's "
                                f"{COMPACT_FORMAT} ({'update qpguide, or ' if newer else ''}"
                                "rebuild its results folder with `qpguide run STUDY --fresh "
                                "-o FOLDER`)")
    raw = payload.tobytes()
    kw: dict[str, Any] = {}
    signals: dict[str, NDArray[Any]] = {}
    for name, entry in storage["arrays"].items():
        start, n = int(entry["offset"]), int(entry["length"])
        data = _inflate(raw[start:start + n], 8 * math.prod(int(k) for k in entry["shape"]),
                        name) if n else b""
        a = _decode(entry, data)
        if name.startswith("signal__"):
            signals[name[len("signal__"):]] = a
        else:
            kw[name] = a
    return kw, signals
