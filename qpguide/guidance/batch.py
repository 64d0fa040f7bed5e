"""The closed-form laws over a batch of ``B`` states at once, vectorised with numpy.

The same equations as the scalar laws, term for term and in the same order
of operations, on arrays of shape ``(B,)`` (one entry per run) and ``(N, B)``
(wheels by runs): the four tasks of eqs. (38)-(41) / (47)-(50) from
:meth:`~qpguide.guidance.base.TaskGuidance.task_terms`, their weights by
``sigma`` (eqs. (31)-(34), :func:`~qpguide.saturation.saturation_weights`),
by the ratio test of ``exact`` (:func:`~qpguide.guidance.exact.exact_weights`)
or by the baselines' rules, and the wheel speeds held within the bound
(:meth:`~qpguide.guidance.base.TaskGuidance._bounded_wheel_speeds`). The
scalar laws are the reference: ``tests/test_batch.py`` checks that every
command, weight, capacity and saturation flag of a batch equals theirs.

Each run of a batch may have its own gains ``Kr``, ``Kphi`` and capacity
``c1``: a design sweep evaluates a whole population at once.

:func:`batch_law` builds the batched form of a law object;
:func:`batchable` says whether a law has one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide import validate
from qpguide.errors import NonFiniteInputError, OptionError
from qpguide.guidance.base import GuidanceLaw, TaskGuidance, first_capacity
from qpguide.guidance.baselines import ClipGuidance, ScaleGuidance, UnsaturatedGuidance
from qpguide.guidance.exact import RELATIVE_ZERO, ExactGuidance
from qpguide.guidance.sigma_law import SigmaGuidance
from qpguide.references import RefSample
from qpguide.saturation import IDLE_TASK
from qpguide.tasks import position_gain, wrap_angles

__all__ = ["BatchLaw", "BatchCommand", "batch_law", "batchable", "BATCHABLE"]

Array = NDArray[np.float64]
Report = Callable[[], tuple[NDArray[np.float64], NDArray[np.float64]]]

BATCHABLE = ("unsaturated", "clip", "scale", "sigma", "exact")
"""Registry names of the laws with a batched form (``exact`` without ``a_max``)."""

def batchable(controller: GuidanceLaw) -> bool:
    """Whether ``controller`` has a batched form (:func:`batch_law`).

    The closed-form laws of :data:`BATCHABLE`, as the registry builds them
    (a subclass may change the command, so it is not batched); ``exact``
    only without an acceleration limit (its command depends on the previous
    one through a time-varying box).
    """
    cls = type(controller)
    if cls not in _KINDS:
        return False
    return not (cls is ExactGuidance and controller.accel_limit is not None)  # type: ignore[attr-defined]


@dataclass
class BatchCommand:
    """One step's commands of a batch.

    Attributes
    ----------
    qdot : (N, B) array
        Wheel-speed commands [rad/s].
    saturated : (B,) bool array
    ex, ey : (B,) arrays
        ``e_r = r_d - r`` of eq. (23) at this step [m] (inertial frame).
    e_phi : (B,) array
        ``e_phi`` of eq. (24), wrapped to ``(-pi, pi]`` [rad].
    cos_phi, sin_phi : (B,) arrays
        The rotation the tasks were formed with (the simulator reuses it).
    """

    qdot: Array
    saturated: NDArray[np.bool_]
    ex: Array
    ey: Array
    e_phi: Array
    cos_phi: Array
    sin_phi: Array
    _report: Callable[[], tuple[Array, Array]] = field(repr=False)

    @property
    def weights_and_capacities(self) -> tuple[Array, Array]:
        """``(weights, capacities)``, (4, B) arrays as the scalar law reports them
        (priority order; NaN where undefined). Formed on demand: a batch that
        records only the metrics never needs them."""
        return self._report()


def _per_run(name: str, value: ArrayLike | None, default: float, size: int) -> Array:
    if value is None:
        return np.full(size, default)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape != (size,):
        raise OptionError(f"{name}: must be one value per run ({size}), got shape {a.shape}")
    return a


class BatchLaw:
    """The batched form of a closed-form law (module docstring).

    Parameters
    ----------
    controller : TaskGuidance
        A law of :data:`BATCHABLE` (:func:`batchable`): its kind, robot,
        priority, and its gains and ``c1`` where the batch gives none.
    size : int
        ``B``, runs in the batch.
    kr : (B,) or (B, 2, 2) array_like, optional
        Each run's ``Kr`` [1/s] (validated as the scalar law does).
    kphi : (B,) array_like, optional
        Each run's ``Kphi`` [1/s].
    c1 : (B,) array_like, optional
        Each run's ``c_1`` (``sigma``, ``exact``).

    Raises
    ------
    OptionError
        A law without a batched form, a gain of the wrong shape or value.
    """

    def __init__(self, controller: GuidanceLaw, size: int, *, kr: ArrayLike | None = None,
                 kphi: ArrayLike | None = None, c1: ArrayLike | None = None) -> None:
        if not batchable(controller):
            raise OptionError(f"simulate_batch: controller {controller.name!r} has no batched "
                              f"form; batched laws: {', '.join(BATCHABLE)} (exact without "
                              "a_max); run it with qpguide.simulate")
        assert isinstance(controller, TaskGuidance)
        self.controller = controller
        self.kind = _KINDS[type(controller)]
        self.size = size = int(size)
        k11, k12, k22 = controller.position_task.kr
        if kr is None:
            self.k11, self.k12, self.k22 = (np.full(size, k) for k in (k11, k12, k22))
        else:
            K = np.asarray(kr, dtype=float)
            if K.ndim == 0:
                K = np.full(size, float(K))
            if K.shape == (size,):
                gains = [position_gain(float(k)) for k in K]
            elif K.shape == (size, 2, 2):
                gains = [position_gain(k) for k in K]
            else:
                raise OptionError(f"kr: must be one gain per run, shape ({size},) or "
                                  f"({size}, 2, 2), got {K.shape}")
            self.k11, self.k12, self.k22 = (np.array(g) for g in zip(*gains, strict=True))
        self.kphi = _per_run("kphi", kphi, controller.heading_task.kphi, size)
        for v in self.kphi:
            validate.positive("kphi", float(v), "1/s")
        if self.kind in ("sigma", "exact"):
            self.c1 = _per_run("c1", c1, controller.c1, size)  # type: ignore[attr-defined]
            for v in self.c1:
                first_capacity(float(v))
        elif c1 is not None:
            raise OptionError(f"c1: {controller.name!r} has no capacity c1; give it only for "
                              "sigma or exact")
        robot = controller.robot
        J = robot.J
        qmax = np.asarray(robot.qdot_max, dtype=float)
        self.qmax = qmax[:, None]
        self._neg_qmax = -self.qmax
        self._zeros = np.zeros(size)  # shared weights of tasks that are zero or fit everywhere
        self._ones = np.ones(size)  # (never written to)
        self._zero_tasks = np.zeros((robot.n_wheels, size))
        self._still = False
        # the normalised rows of TaskGuidance, as (N, 1) columns
        self.rows_a = (J[:, 0] / qmax)[:, None]
        self.rows_b = (J[:, 1] / qmax)[:, None]
        self.ja_n = (J[:, 2] / qmax)[:, None]
        self.ja_inf = float(np.max(np.abs(J[:, 2] / qmax)))
        self.J = J
        self._J_cols = (J[:, 0:1], J[:, 1:2], J[:, 2:3])
        self.position_first = controller.priority == "position" or not controller.uses_priority

    def gains(self, i: int) -> dict[str, Any]:
        """Run ``i``'s options as :meth:`GuidanceLaw.describe` gives them."""
        out: dict[str, Any] = {"kr": [[float(self.k11[i]), float(self.k12[i])],
                                      [float(self.k12[i]), float(self.k22[i])]],
                               "kphi": float(self.kphi[i])}
        if self.kind in ("sigma", "exact"):
            out["c1"] = float(self.c1[i])
        return out

    def command(self, t: float, x: Array, y: Array, phi: Array, ref: RefSample
                ) -> BatchCommand:
        """The commands of every run at time ``t`` from poses ``(x, y, phi)`` (each (B,)).

        Raises
        ------
        NonFiniteInputError
            A non-finite reference sample or pose.
        """
        s0 = t + ref.r[0] + ref.r[1] + ref.rdot[0] + ref.rdot[1] + ref.phi + ref.phidot
        if not math.isfinite(s0):
            raise NonFiniteInputError(f"non-finite input at t = {t}: reference = {tuple(ref)}; "
                                      "check the reference")
        c, s = np.cos(phi), np.sin(phi)
        ex, ey = ref.r[0] - x, ref.r[1] - y
        fx = self.k11 * ex + self.k12 * ey
        fy = self.k12 * ex + self.k22 * ey
        vx, vy = ref.rdot
        pffx, pffy = c * vx + s * vy, c * vy - s * vx
        pfbx, pfby = c * fx + s * fy, c * fy - s * fx
        self._still = ref.phidot == 0.0  # a constant heading: the task phidot_d is zero
        wff = self._zeros if self._still else np.full(self.size, float(ref.phidot))
        e_phi = wrap_angles(ref.phi - phi)
        wfb = self.kphi * e_phi
        kind = self.kind
        errors = (ex, ey, e_phi, c, s)
        if kind in ("unsaturated", "clip", "scale"):
            return self._baseline(pffx + pfbx, pffy + pfby, wff + wfb, errors)
        tasks, norms = self._tasks(pffx, pffy, pfbx, pfby, wff, wfb)
        if kind == "sigma":
            w, report, sat = self._sigma_weights(norms)
        else:
            w, report, sat = self._exact_weights(tasks, norms)
        if self.position_first:
            a_pff, a_pfb, a_wff, a_wfb = w
        else:
            a_wff, a_wfb, a_pff, a_pfb = w
        q = self._bounded(a_pff * pffx + a_pfb * pfbx, a_pff * pffy + a_pfb * pfby,
                          a_wff * wff + a_wfb * wfb)
        return BatchCommand(q, sat, *errors, report)

    # -- the tasks ------------------------------------------------------------------------

    def _tasks(self, pffx: Array, pffy: Array, pfbx: Array, pfby: Array, wff: Array,
               wfb: Array) -> tuple[list[Array], list[Array]]:
        """The four normalised task vectors (N, B) and their norms ``max_j |v_j|`` (B,),
        priority order (``task_vectors``).

        A rotation task is ``ja_n w``: its norm is ``|w| max_j |ja_n_j|``, equal
        bit for bit to the largest ``|ja_n_j w|`` (rounding is monotone and
        sign-symmetric), and one product per run instead of N.
        """
        a, b = self.rows_a, self.rows_b
        pff = a * pffx + b * pffy
        pfb = a * pfbx + b * pfby
        hff = self._zero_tasks if self._still else self.ja_n * wff
        hfb = self.ja_n * wfb
        n_pff = np.abs(pff).max(axis=0)  # = max(max(v), -min(v)) of the scalar law, exactly
        n_pfb = np.abs(pfb).max(axis=0)
        n_hff = np.abs(wff) * self.ja_inf
        n_hfb = np.abs(wfb) * self.ja_inf
        if self.position_first:
            return [pff, pfb, hff, hfb], [n_pff, n_pfb, n_hff, n_hfb]
        return [hff, hfb, pff, pfb], [n_hff, n_hfb, n_pff, n_pfb]

    def _wheels(self, vx: Array, vy: Array, w: Array) -> Array:
        """``J [vx, vy, w]``, (N, B), summed as the scalar law sums it."""
        a, b, c = self._J_cols
        return a * vx + b * vy + c * w

    def _clip(self, q: Array) -> Array:
        """Each wheel within ``[-qdot_max_j, qdot_max_j]``: ``np.clip``'s values, at less
        cost (timeit, 3000 entries: 4.6 us against 5.8)."""
        return np.minimum(np.maximum(q, self._neg_qmax), self.qmax)

    def _bounded(self, vx: Array, vy: Array, w: Array) -> Array:
        """``J [vx, vy, w]`` with the rounding residue beyond the bound clipped."""
        q = self._wheels(vx, vy, w)
        self._check_finite(q)
        return self._clip(q)

    @staticmethod
    def _check_finite(q: Array) -> None:
        # One sum is finite iff every entry is (overflow aside, which deserves the error too).
        if not math.isfinite(float(q.sum())):
            bad = np.flatnonzero(~np.isfinite(q).all(axis=0))
            which = f"run {int(bad[0])}" if bad.size else "a run"
            raise NonFiniteInputError(f"non-finite command of {which} of the batch: the inputs "
                                      "are finite but the command overflows: check the start "
                                      "poses and the reference")

    # -- the weights ----------------------------------------------------------------------

    def _sigma_weights(self, norms: list[Array]
                       ) -> tuple[list[Array], Report, NDArray[np.bool_]]:
        """Eqs. (31)-(34) per run (:func:`~qpguide.saturation.saturation_weights`)."""
        c = self.c1.copy()
        weights, caps = [], []
        sat = np.zeros(self.size, dtype=bool)
        zeros = self._zeros
        with np.errstate(divide="ignore", invalid="ignore"):
            for x in norms:
                caps.append(c)
                if not x.any():  # the task is zero in every run
                    weights.append(zeros)
                    continue
                # sigma(x, c) = 1 below c, c / x above; the capacity left is
                # max(c - x, 0) (exactly 0 once the task is scaled, eq. (34))
                w = np.minimum(1.0, c / x)
                zero = x == 0.0
                if zero.any():
                    w[zero] = 0.0
                c = np.maximum(c - x, 0.0)
                weights.append(w)
                sat |= (w < 1.0) & ~zero

        def report() -> tuple[Array, Array]:
            return _idle_zero(weights, norms), np.array(caps)

        return weights, report, sat

    def _exact_weights(self, tasks: list[Array], norms: list[Array]
                       ) -> tuple[list[Array], Report, NDArray[np.bool_]]:
        """The ratio test of ``exact`` per run (:func:`~qpguide.guidance.exact.exact_weights`).

        Exact rewrites of the scalar steps that save array operations: on the
        first task ``p = 0``, so ``alpha = min(1, c1 / ||v||)`` and the new load
        is ``alpha ||v||`` (rounding is monotone); a ratio
        ``(c1 + p_j) / -v_j`` is computed as ``(c1 - sign(v_j) p_j) / |v_j|``
        (negation and multiplication by -1 are exact); a task that is zero in
        every run, or fits in every run, skips the ratio test.
        """
        c1 = self.c1
        weights, caps = [], []
        zeros, ones = self._zeros, self._ones
        with np.errstate(divide="ignore", invalid="ignore"):
            v, vmax = tasks[0], norms[0]
            sat = vmax > c1
            alpha = np.minimum(1.0, c1 / vmax)
            zero = vmax == 0.0
            if zero.any():
                alpha[zero] = 0.0
            caps.append(c1.copy())
            weights.append(alpha)
            p = alpha * v
            load = alpha * vmax
            for v, vmax in zip(tasks[1:], norms[1:], strict=True):
                caps.append(c1 - load)
                if not vmax.any():  # zero in every run: p and the load stay
                    weights.append(zeros)
                    continue
                fits = load + vmax <= c1
                if fits.all():
                    weights.append(ones)
                    p = p + v
                    load = np.abs(p).max(axis=0)
                    continue
                zero = vmax == 0.0
                first = load == 0.0
                # 1 where it fits (then c1 / vmax >= 1), c1 / vmax where it is first
                alpha = np.minimum(1.0, c1 / vmax)
                test = ~(fits | first | zero)  # the ratio test proper
                if test.any():
                    av = np.abs(v)
                    r = (c1 - np.sign(v) * p) / av
                    r = np.where(av > RELATIVE_ZERO * vmax, r, np.inf)
                    general = np.minimum(1.0, r.min(axis=0))
                    alpha = np.where(test, general, alpha)
                    sat |= test & (general < 1.0)
                sat |= ~zero & ~fits & first
                alpha = np.maximum(alpha, 0.0)  # <= 0 from rounding only: p is within the bound
                if zero.any():
                    alpha[zero] = 0.0
                weights.append(alpha)
                p = p + alpha * v
                load = np.abs(p).max(axis=0)

        def report() -> tuple[Array, Array]:
            return (_idle_zero(weights, norms),
                    np.array([np.where(cc >= IDLE_TASK, cc, 0.0) for cc in caps]))

        return weights, report, sat

    def _baseline(self, vx: Array, vy: Array, w: Array,
                  errors: tuple[Array, Array, Array, Array, Array]) -> BatchCommand:
        """``unsaturated``, ``clip`` and ``scale`` on the unsaturated twist of eq. (26)."""
        nan = np.full((4, self.size), math.nan)
        if self.kind == "scale":
            load = np.max(np.abs(self._wheels(vx, vy, w)) / self.qmax, axis=0)
            with np.errstate(divide="ignore"):
                s = np.where(load > 1.0, 1.0 / load, 1.0)
            q = self._bounded(s * vx, s * vy, s * w)
            return BatchCommand(q, load > 1.0, *errors,
                                lambda: (np.broadcast_to(s, (4, self.size)).copy(), nan))
        q = self._wheels(vx, vy, w)
        self._check_finite(q)
        sat = np.any(np.abs(q) > self.qmax, axis=0)
        if self.kind == "unsaturated":
            return BatchCommand(q, sat, *errors, lambda: (np.ones((4, self.size)), nan))
        return BatchCommand(self._clip(q), sat, *errors,
                            lambda: (nan, nan))


def _idle_zero(factors: list[Array], norms: list[Array]) -> Array:
    """:func:`~qpguide.saturation.report_weights` per run: 0 for an idle task."""
    return np.array([np.where(x >= IDLE_TASK, w, 0.0)
                     for w, x in zip(factors, norms, strict=True)])


_KINDS: dict[type, str] = {
    UnsaturatedGuidance: "unsaturated",
    ClipGuidance: "clip",
    ScaleGuidance: "scale",
    SigmaGuidance: "sigma",
    ExactGuidance: "exact",
}


def batch_law(controller: GuidanceLaw, size: int, *, kr: ArrayLike | None = None,
              kphi: ArrayLike | None = None, c1: ArrayLike | None = None) -> BatchLaw:
    """The batched form of ``controller`` for ``size`` runs (:class:`BatchLaw`)."""
    return BatchLaw(controller, size, kr=kr, kphi=kphi, c1=c1)
