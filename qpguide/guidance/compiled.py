"""The closed-form laws' per-run arithmetic as compiled functions (numba), optional.

The scalar arithmetic of one run's command, for the compiled closed loop of
:mod:`qpguide.sim.batch_kernel` (``simulate_batch(..., kernel="numba")``):
the errors and the four tasks of eqs. (38)-(41) / (47)-(50)
(:meth:`~qpguide.guidance.base.TaskGuidance.task_terms`), their weights by
``sigma`` (eqs. (31)-(34), :func:`~qpguide.saturation.saturation_weights`), by
the ratio test of ``exact`` (:func:`~qpguide.guidance.exact.sequential_weights`)
or by the baselines' rules (:mod:`~qpguide.guidance.baselines`), and the wheel
speeds held within the bound with the rounding residue clipped
(:meth:`~qpguide.guidance.base.TaskGuidance._bounded_wheel_speeds`). A command
is :func:`errors_and_tasks`, then :func:`baseline_command`,
:func:`sigma_command` or :func:`exact_command`, which write the wheel speeds
and the reports into a workspace (:func:`workspace`).

The same operations in the same order as the scalar laws and as their numpy
form (:class:`~qpguide.guidance.batch.BatchLaw`, the reference), so that the
results agree bit for bit (``tests/test_batch_kernel.py``):

- no ``fastmath``: LLVM neither reorders nor contracts a multiply and an add
  into a fused multiply-add (numba emits no ``contract`` flag; checked on an
  x86-64 with FMA units: the compiled loop has no ``vfmadd`` instruction);
- IEEE division (``error_model="numpy"``: ``x / 0`` is ``inf``, not an
  exception);
- ``math.sin``, ``math.cos`` of the C library that Python's ``math`` and
  numpy call too (LLVM merges a ``sin`` and a ``cos`` of one angle into the
  library's ``sincos``, which gives the same bits), ``math.hypot`` as the C
  library's ``hypot``, which ``np.hypot`` calls (Python's own ``math.hypot``
  differs from it in the last bit on about 0.2 % of arguments; the errors of
  every path come from ``np.hypot`` or from this), and ``np.fmod`` as the C
  library's ``fmod``;
- where numpy propagates a NaN through ``np.minimum`` / ``np.maximum``, so do
  these functions (only an overflowing command, which is refused, has one).

numba is optional (``pip install 'qpguide[fast]'``): without it this module
still imports, :func:`available` is False and the functions are plain Python
(correct, and far too slow to be useful; ``simulate_batch`` then uses the
numpy path). ``cache=True``: compiled code is kept on disk (``__pycache__``,
or ``NUMBA_CACHE_DIR``), so another process loads it instead of compiling.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from qpguide.guidance.exact import RELATIVE_ZERO
from qpguide.saturation import IDLE_TASK

try:  # optional: the compiled kernel only
    import numba
except ImportError:  # pragma: no cover - exercised where numba is not installed
    numba = None  # type: ignore[assignment]

__all__ = ["available", "jit", "inline", "FROZEN_CONSTANTS", "KINDS", "UNSATURATED", "CLIP",
           "SCALE", "SIGMA", "EXACT", "workspace", "WS_ROWS", "ROW_Q", "ROW_WEIGHTS",
           "ROW_CAPACITIES", "wrap_angle", "task_terms", "translation_norm",
           "bounded_wheel_speeds", "sigma_step", "errors_and_tasks", "baseline_command",
           "sigma_command", "exact_command"]

Array = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])

UNSATURATED, CLIP, SCALE, SIGMA, EXACT = 0, 1, 2, 3, 4
KINDS = {"unsaturated": UNSATURATED, "clip": CLIP, "scale": SCALE, "sigma": SIGMA,
         "exact": EXACT}
"""Registry name of a batched law -> the integer the compiled functions branch on."""

FROZEN_CONSTANTS = {"RELATIVE_ZERO": RELATIVE_ZERO, "IDLE_TASK": IDLE_TASK}
"""The constants these functions take from other modules: numba freezes them into the
compiled code, so the cache key holds their values
(:func:`qpguide.sim.batch_kernel.cache_key`)."""

_PI = math.pi
_TWO_PI = 2.0 * math.pi  # as qpguide.tasks has it
_NAN = math.nan


def available() -> bool:
    """Whether numba is installed, so that the functions of this module are compiled."""
    return numba is not None


def jit(fn: F) -> F:
    """``numba.njit`` as this package compiles: cached on disk, IEEE division, no fastmath.

    Without numba, ``fn`` itself. Where numba finds no writable place for its
    cache (a read-only install without ``NUMBA_CACHE_DIR``), not cached: each
    process compiles.
    """
    return _njit(fn)


def inline(fn: F) -> F:
    """:func:`jit`, inlined into its callers by numba (not left to LLVM's cost model: a
    call with array arguments costs reference counting on each of them)."""
    return _njit(fn, inline="always")


def _njit(fn: F, **options: Any) -> F:
    if numba is None:
        return fn
    try:
        return cast(F, numba.njit(cache=True, error_model="numpy", nogil=True,
                                  **options)(fn))
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return cast(F, numba.njit(cache=False, error_model="numpy", nogil=True,
                                  **options)(fn))


# -- the workspace ------------------------------------------------------------------------
#
# Every array a command reads or writes is a row of one (WS_ROWS, max(N, 4)) array: a
# compiled function that takes arrays pays an atomic reference-count increment and
# decrement for each of them where numba cannot prove them unneeded, which it cannot once
# the arrays are used on some branches only (the ratio test, the laws' branches): measured on
# the paper's robot, a dozen such arrays made a run-step about three times slower (sigma 185
# ns against 57, exact 213 against 84). With one array and the wheel count, there is one
# pair to prune, and numba prunes it.

ROW_A, ROW_B, ROW_JA = 0, 1, 2
"""Rows of the workspace: ``J[:, 0] / qdot_max``, ``J[:, 1] / qdot_max``, ``J[:, 2] / qdot_max``."""
ROW_J0, ROW_J1, ROW_J2, ROW_QMAX = 3, 4, 5, 6
"""``J``'s columns and ``qdot_max``."""
ROW_PFF, ROW_PFB, ROW_P = 7, 8, 9
"""Scratch of ``exact``: the translation tasks and the partial sum."""
ROW_Q = 10
"""The command ``qdot`` [rad/s] (out)."""
ROW_WEIGHTS, ROW_CAPACITIES = 11, 12
"""The reported weights and capacities, priority order (out; the first four entries)."""
WS_ROWS = 13


@jit
def workspace(J: Array, qmax: Array) -> tuple[Array, float]:
    """The workspace of a robot, and ``max_j |J_a,j / qdot_max_j|``.

    The normalised rows as :class:`~qpguide.guidance.base.TaskGuidance`
    forms them (``J[j, 0] / qdot_max[j]``, ...).
    """
    n = qmax.size
    ws = np.zeros((WS_ROWS, max(n, 4)))
    ja_inf = 0.0
    for j in range(n):
        m = qmax[j]
        ws[ROW_A, j] = J[j, 0] / m
        ws[ROW_B, j] = J[j, 1] / m
        g = J[j, 2] / m
        ws[ROW_JA, j] = g
        ws[ROW_J0, j] = J[j, 0]
        ws[ROW_J1, j] = J[j, 1]
        ws[ROW_J2, j] = J[j, 2]
        ws[ROW_QMAX, j] = m
        if math.fabs(g) > ja_inf:
            ja_inf = math.fabs(g)
    return ws, ja_inf


# -- elementary steps ---------------------------------------------------------------------

@inline
def _min1(r: float) -> float:
    """``np.minimum(1.0, r)``: NaN propagates."""
    if r < 1.0 or r != r:
        return r
    return 1.0


@inline
def _max0(r: float) -> float:
    """``np.maximum(r, 0.0)``: NaN propagates."""
    if r > 0.0 or r != r:
        return r
    return 0.0


@inline
def wrap_angle(a: float) -> float:
    """:func:`qpguide.tasks.wrap_angle`: the same ``fmod`` steps.

    ``fmod(x, 2 pi)`` is ``x`` itself (exactly, signed zeros included) for
    ``|x| < 2 pi``, the usual case; the library call is made only beyond.
    """
    w = a + _PI
    if not -_TWO_PI < w < _TWO_PI:
        w = np.fmod(w, _TWO_PI)
    if w <= 0.0:
        w += _TWO_PI
    return w - _PI


@inline
def task_terms(c: float, s: float, ex: float, ey: float, vx: float, vy: float, e_phi: float,
               k11: float, k12: float, k22: float, kphi: float
               ) -> tuple[float, float, float, float, float]:
    """Body-frame ``R' rdot_d``, ``R' Kr e_r`` and ``Kphi e_phi``, as
    :meth:`~qpguide.guidance.base.TaskGuidance.task_terms` forms them.

    Returns ``(pff_x, pff_y, pfb_x, pfb_y, wfb)``; ``wff`` is ``phidot_d`` itself.
    """
    fx = k11 * ex + k12 * ey
    fy = k12 * ex + k22 * ey
    return (c * vx + s * vy, c * vy - s * vx, c * fx + s * fy, c * fy - s * fx, kphi * e_phi)


@inline
def translation_norm(ws: Array, n: int, bx: float, by: float) -> float:
    """``max_j |J_n,l [bx, by]|_j`` in units of the wheel limits, as
    ``TaskGuidance._translation_norm``."""
    m = 0.0
    for j in range(n):
        z = ws[ROW_A, j] * bx + ws[ROW_B, j] * by
        if z > m:
            m = z
        elif -z > m:
            m = -z
    return m


@inline
def bounded_wheel_speeds(ws: Array, n: int, vx: float, vy: float, w: float) -> bool:
    """``qdot = J [vx, vy, w]`` into the command row, the rounding residue beyond each bound
    clipped.

    As :meth:`~qpguide.guidance.base.TaskGuidance._bounded_wheel_speeds`;
    returns whether the command is finite (its sum in wheel order, as there).
    """
    total = 0.0
    for j in range(n):
        v = ws[ROW_J0, j] * vx + ws[ROW_J1, j] * vy + ws[ROW_J2, j] * w
        total += v
        m = ws[ROW_QMAX, j]
        ws[ROW_Q, j] = m if v > m else -m if v < -m else v
    return math.isfinite(total)


@inline
def sigma_step(x: float, c: float) -> tuple[float, float, bool]:
    """One task of eqs. (31)-(34): ``(sigma(x, c), capacity left, scaled)``.

    In the numpy form of :class:`~qpguide.guidance.batch.BatchLaw`
    (``min(1, c / x)`` and ``max(c - x, 0)``), which equals
    :func:`~qpguide.saturation.saturation_weights` bit for bit.
    """
    if x == 0.0:
        return 0.0, c, False
    w = _min1(c / x)
    return w, _max0(c - x), w < 1.0


# -- one command ----------------------------------------------------------------------------
#
# A command is errors_and_tasks, then the law's own function (baseline_command,
# sigma_command or exact_command), into the workspace's command and report rows; the caller
# branches on the law between them. (One function over every law, branching inside, ran
# three times slower, for the reason "the workspace" gives.)

@inline
def errors_and_tasks(x: float, y: float, phi: float, r_x: float, r_y: float, rdot_x: float,
                     rdot_y: float, phi_d: float, phidot_d: float, k11: float, k12: float,
                     k22: float, kphi: float
                     ) -> tuple[float, float, float, float, float, float, float, float, float,
                                float, float]:
    """The errors of eqs. (23)-(24) at the true pose and the four tasks' terms.

    Returns
    -------
    (ex, ey, e_phi, cos_phi, sin_phi, pff_x, pff_y, pfb_x, pfb_y, wff, wfb)
        ``e_r = r_d - r``, ``e_phi`` wrapped; the rotation the tasks were
        formed with; the body-frame terms of :func:`task_terms`; ``wff =
        phidot_d`` (``+0`` for a constant heading, as
        :class:`~qpguide.guidance.batch.BatchLaw` has it).
    """
    c = math.cos(phi)
    s = math.sin(phi)
    ex = r_x - x
    ey = r_y - y
    e_phi = wrap_angle(phi_d - phi)
    pffx, pffy, pfbx, pfby, wfb = task_terms(c, s, ex, ey, rdot_x, rdot_y, e_phi, k11, k12,
                                             k22, kphi)
    wff = 0.0 if phidot_d == 0.0 else phidot_d
    return ex, ey, e_phi, c, s, pffx, pffy, pfbx, pfby, wff, wfb


@inline
def baseline_command(kind: int, vx: float, vy: float, w: float, ws: Array, n: int
                     ) -> tuple[bool, bool]:
    """``unsaturated``, ``clip`` or ``scale`` on the unsaturated twist ``(vx, vy, w)`` of
    eq. (26) (:mod:`~qpguide.guidance.baselines`); returns ``(saturated, finite)``."""
    if kind == SCALE:
        load = 0.0
        for j in range(n):
            z = math.fabs(ws[ROW_J0, j] * vx + ws[ROW_J1, j] * vy + ws[ROW_J2, j] * w)
            z = z / ws[ROW_QMAX, j]
            if z > load or z != z:  # np.max: NaN propagates
                load = z
        sat = load > 1.0
        s = 1.0 / load if sat else 1.0
        for h in range(4):
            ws[ROW_WEIGHTS, h] = s
            ws[ROW_CAPACITIES, h] = _NAN
        ok = bounded_wheel_speeds(ws, n, s * vx, s * vy, s * w)
    else:
        total = 0.0
        sat = False
        for j in range(n):
            v = ws[ROW_J0, j] * vx + ws[ROW_J1, j] * vy + ws[ROW_J2, j] * w
            total += v
            m = ws[ROW_QMAX, j]
            if math.fabs(v) > m:
                sat = True
            if kind == CLIP:
                v = m if v > m else -m if v < -m else v
            ws[ROW_Q, j] = v
        one = 1.0 if kind == UNSATURATED else _NAN
        for h in range(4):
            ws[ROW_WEIGHTS, h] = one
            ws[ROW_CAPACITIES, h] = _NAN
        ok = math.isfinite(total)
    return sat, ok


@inline
def sigma_command(position_first: bool, c1: float, pffx: float, pffy: float, pfbx: float,
                  pfby: float, wff: float, wfb: float, ws: Array, n: int, ja_inf: float
                  ) -> tuple[bool, bool]:
    """``sigma``'s command (eqs. (31)-(34), :class:`~qpguide.guidance.sigma_law.SigmaGuidance`);
    returns ``(saturated, finite)``."""
    n_pff = translation_norm(ws, n, pffx, pffy)
    n_pfb = translation_norm(ws, n, pfbx, pfby)
    n_hff = math.fabs(wff) * ja_inf  # = max_j |J_a,j wff| / qdot_max_j exactly
    n_hfb = math.fabs(wfb) * ja_inf
    if position_first:
        x0, x1, x2, x3 = n_pff, n_pfb, n_hff, n_hfb
    else:
        x0, x1, x2, x3 = n_hff, n_hfb, n_pff, n_pfb
    w0, k1, s0 = sigma_step(x0, c1)
    w1, k2, s1 = sigma_step(x1, k1)
    w2, k3, s2 = sigma_step(x2, k2)
    w3, _, s3 = sigma_step(x3, k3)
    ws[ROW_WEIGHTS, 0] = w0 if x0 >= IDLE_TASK else 0.0
    ws[ROW_WEIGHTS, 1] = w1 if x1 >= IDLE_TASK else 0.0
    ws[ROW_WEIGHTS, 2] = w2 if x2 >= IDLE_TASK else 0.0
    ws[ROW_WEIGHTS, 3] = w3 if x3 >= IDLE_TASK else 0.0
    ws[ROW_CAPACITIES, 0] = c1
    ws[ROW_CAPACITIES, 1] = k1
    ws[ROW_CAPACITIES, 2] = k2
    ws[ROW_CAPACITIES, 3] = k3
    if position_first:
        a_pff, a_pfb, a_wff, a_wfb = w0, w1, w2, w3
    else:
        a_wff, a_wfb, a_pff, a_pfb = w0, w1, w2, w3
    ok = bounded_wheel_speeds(ws, n, a_pff * pffx + a_pfb * pfbx, a_pff * pffy + a_pfb * pfby,
                              a_wff * wff + a_wfb * wfb)
    return s0 or s1 or s2 or s3, ok


@inline
def exact_command(position_first: bool, c1: float, pffx: float, pffy: float, pfbx: float,
                  pfby: float, wff: float, wfb: float, ws: Array, n: int, ja_inf: float
                  ) -> tuple[bool, bool]:
    """``exact``'s command (:class:`~qpguide.guidance.exact.ExactGuidance` without
    ``a_max``); returns ``(saturated, finite)``.

    The translation tasks and their norms as ``ExactGuidance._task_weights``
    forms them, then the ratio test of
    :func:`~qpguide.guidance.exact.sequential_weights` step for step: a
    heading task by its rate (its norm ``|w| max_j |J_a,j|``, its wheel
    entries ``J_a,j w`` formed where the ratio test or the partial sum needs
    them), the partial sum's load from the loop that forms it, the partial
    sum after the last task not formed.
    """
    n_ff = 0.0
    n_fb = 0.0
    for j in range(n):
        a = ws[ROW_A, j]
        b = ws[ROW_B, j]
        z = a * pffx + b * pffy
        ws[ROW_PFF, j] = z
        if z > n_ff:
            n_ff = z
        elif -z > n_ff:
            n_ff = -z
        z = a * pfbx + b * pfby
        ws[ROW_PFB, j] = z
        if z > n_fb:
            n_fb = z
        elif -z > n_fb:
            n_fb = -z
        ws[ROW_P, j] = 0.0  # the partial sum before the first task
    n_hff = math.fabs(wff) * ja_inf
    n_hfb = math.fabs(wfb) * ja_inf
    nc1 = -c1
    load = 0.0  # max_j |p_j|
    saturated = False
    a_pff = a_pfb = a_wff = a_wfb = 0.0
    for h in range(4):
        translation = (h < 2) == position_first
        feedback = h == 1 or h == 3  # the second task of its pair (Kr e_r, Kphi e_phi)
        row = ROW_PFB if feedback else ROW_PFF  # (translation tasks only)
        rate = 0.0
        if translation:
            vmax = n_fb if feedback else n_ff
        else:
            rate = wfb if feedback else wff
            vmax = n_hfb if feedback else n_hff
        cap = c1 - load
        ws[ROW_CAPACITIES, h] = cap if cap >= IDLE_TASK else 0.0
        ws[ROW_WEIGHTS, h] = 0.0
        if vmax == 0.0:
            continue
        if load + vmax <= c1:  # fits on every wheel whatever the signs
            alpha = 1.0
        elif load == 0.0:
            alpha = c1 / vmax
            saturated = True
        else:
            alpha = 1.0
            # entries at rounding level (no lever arm for this task) must not block it
            tiny = RELATIVE_ZERO * vmax
            ntiny = -tiny
            for j in range(n):
                vj = ws[row, j] if translation else ws[ROW_JA, j] * rate
                pj = ws[ROW_P, j]
                if vj > tiny:
                    r = (c1 - pj) / vj
                elif vj < ntiny:
                    r = (nc1 - pj) / vj  # = (c1 + pj) / -vj, bit for bit
                else:
                    continue
                if r < alpha:
                    alpha = r
                    if r <= 0.0:  # the task gets no share, whatever the other wheels
                        break
            if alpha < 1.0:
                saturated = True
            if alpha <= 0.0:  # < 0 from rounding only: p is within the bound
                continue
        if translation:
            if feedback:
                a_pfb = alpha
            else:
                a_pff = alpha
        elif feedback:
            a_wfb = alpha
        else:
            a_wff = alpha
        if vmax >= IDLE_TASK:
            ws[ROW_WEIGHTS, h] = alpha
        if h == 3:
            break
        if load == 0.0 and alpha == 1.0:  # 0 + 1 v_j is v_j (up to the sign of a zero)
            for j in range(n):
                ws[ROW_P, j] = ws[row, j] if translation else ws[ROW_JA, j] * rate
            load = vmax
            continue
        load = 0.0
        for j in range(n):
            vj = ws[row, j] if translation else ws[ROW_JA, j] * rate
            z = ws[ROW_P, j] + alpha * vj
            ws[ROW_P, j] = z
            if z > load:
                load = z
            elif -z > load:
                load = -z
    ok = bounded_wheel_speeds(ws, n, a_pff * pffx + a_pfb * pfbx, a_pff * pffy + a_pfb * pfby,
                              a_wff * wff + a_wfb * wfb)
    return saturated, ok
