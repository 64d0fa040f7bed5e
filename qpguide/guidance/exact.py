"""``"exact"``: exact sequential priority scaling (the lexicographic optimum of the weights).

Same task lists as the paper's law (eqs. (38)-(41), (47)-(50)); the weight of
task ``h`` is the largest ``alpha_h`` in ``[0, 1]`` such that
``|sum_{k<=h} alpha_k qdot_k|_j <= qdot_max_j`` on every wheel, given the
weights of the tasks above it. It solves "maximise alpha_1, then alpha_2, ..."
exactly, by a ratio test per wheel, and is never more conservative than
``sigma``: the paper bounds the partial sum with the triangle inequality,
``||sum_k alpha_k qdot_k||_inf <= sum_k alpha_k ||qdot_k||_inf``, whose terms can
sit on different wheels, and so reserves capacity that no wheel needs.

With ``a_max`` (a wheel-acceleration limit, or ``"traction"``) each command
also stays in the box ``[qdot_prev - a_max dt, qdot_prev + a_max dt]``, ``dt``
the time since the previous command (:mod:`qpguide.limits`): the ratio test
runs on the wheel-speed bound as without ``a_max``, and the change from the
previous command is then scaled onto the box
(:meth:`~qpguide.limits.WheelAccelerationLimit.limit_change`), which keeps
the task structure and the direction of the change. A ratio test on the box
itself cannot: the box need not contain zero, so the partial sums start
outside it. Measured on the paper start (Volksbot, circle, traction bounds,
dynamic plant): weighting each task by the largest ``alpha_h`` that keeps the
wheels it moves in the box settled the heading first under position priority
(3.85 s against 8.39 s) and the position first under heading priority, in
every run; starting the sum at the box point nearest to rest left both tasks
unsettled. Scaling the change keeps the priorities and settles the position
in 6.06 s (5.97 s without the limit).

Weights (``docs/method.md``, "Weights"). ``weights[h]`` is ``alpha_h``, the
factor the command multiplies task ``h`` by (``qdot = J sum_h alpha_h task_h``),
in ``[0, 1]``; an idle task (``||qdot_h||_inf`` below
:data:`~qpguide.saturation.IDLE_TASK` of the limit) reports 0, as eq. (31)
gives a zero task, whatever factor rounding gave it. ``capacities[h]`` is the
headroom ``c1 - max_j |p_j|`` before task ``h``, reported as 0 below
:data:`~qpguide.saturation.IDLE_TASK` (a residue of rounding, or a negative
ulp). With ``a_max`` the weights are those of the speed-bounded target
``q``; the command is ``qdot_prev + s (q - qdot_prev)`` with the ``s`` in
``(0, 1]`` of :meth:`~qpguide.limits.WheelAccelerationLimit.limit_change`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.guidance.base import TaskGuidance, Terms, first_capacity
from qpguide.limits import CommandHistory, acceleration_limit
from qpguide.references import Reference
from qpguide.robot.model import Robot
from qpguide.saturation import IDLE_TASK

__all__ = ["ExactGuidance", "exact_weights", "sequential_weights", "RELATIVE_ZERO"]

RELATIVE_ZERO = 1e-13
"""Task entries below this fraction of the task's largest entry count as zero."""

_Task = tuple[list[float] | None, float, float]
"""``(normalised wheel vector or None, heading rate, norm)`` of one task
(:func:`sequential_weights`)."""


def exact_weights(tasks: Sequence[Sequence[float]], c1: float = 1.0
                  ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Largest sequential weights that keep every normalised wheel speed within ``c1``.

    Parameters
    ----------
    tasks : sequence of (N,) sequences
        Task wheel speeds normalised by each wheel's limit, highest priority first.
    c1 : float
        Bound on every normalised wheel speed, ``(0, 1]``.

    Returns
    -------
    weights : tuple of float
        ``alpha_h`` in ``[0, 1]``, as :class:`ExactGuidance` reports them: an
        idle task (norm below :data:`~qpguide.saturation.IDLE_TASK`) gets 0,
        as ``sigma`` gives a zero task (eq. (31)).
    capacities : tuple of float
        ``c1 - max_j |p_j|`` before task ``h``, with ``p`` the weighted sum of
        the tasks above it: the headroom on the most loaded wheel (0 below
        :data:`~qpguide.saturation.IDLE_TASK`).

    Notes
    -----
    For wheel ``j`` and task entry ``v_j`` the constraint
    ``-c1 <= p_j + alpha v_j <= c1`` gives ``alpha <= (c1 - p_j) / v_j`` for
    ``v_j > 0`` and ``alpha <= (c1 + p_j) / -v_j`` for ``v_j < 0``; ``alpha``
    is the minimum of these ratios and 1.
    """
    specs: list[_Task] = []
    for v in tasks:
        vl = [float(x) for x in v]
        specs.append((vl, 0.0, max(max(vl), -min(vl))))
    n = len(tasks[0]) if len(tasks) else 0
    _, reported, caps, _ = sequential_weights(specs, c1, [0.0] * n, ())
    return tuple(reported), tuple(caps)


def sequential_weights(tasks: Sequence[_Task], c1: float, zeros: list[float],
                       ja: Sequence[float]) -> tuple[list[float], list[float], list[float], bool]:
    """The ratio test: each task's largest weight given the weighted sum of those above.

    The one implementation behind :func:`exact_weights` and
    :class:`ExactGuidance` (plain floats: for N = 3..8 several times faster
    than numpy on such short vectors). What it saves over a literal version:

    - a heading task is given by its rate ``w`` (``v = None``): its norm is
      ``|w| max_j |J_a,j|`` (rounding is monotone, so this is the largest
      ``|J_a,j w|`` exactly); its ratio test forms the entries ``J_a,j w``
      one by one (the same products, no list: the loop is written twice,
      for a heading and for a wheel vector), and its wheel vector is formed
      only when a partial sum needs it;
    - a ratio ``(c1 + p_j) / -v_j`` is computed as ``(-c1 - p_j) / v_j``,
      the same float (negation is exact and rounding symmetric), without
      negating ``v_j``; the test stops at the first ratio ``<= 0``, which
      sets the weight to 0 whatever the other wheels give;
    - the partial sum's load comes out of the loop that forms it, and the
      partial sum after the last task is not formed.

    Together these bring ``exact`` to the price of ``sigma`` (``qpguide bench
    guidance``, "exact against sigma").

    Parameters
    ----------
    tasks : sequence of (vector or None, rate, norm)
        Each task's normalised wheel vector (or ``None`` and its heading rate)
        and its norm ``max_j |v_j|``, priority order.
    c1 : float
        Bound on every normalised wheel speed.
    zeros : list of float
        ``N`` zeros (the partial sum before the first task; not modified).
    ja : sequence of float
        ``J_a,j / qdot_max_j`` (for the heading tasks; empty if there are none).

    Returns
    -------
    weights, reported, capacities : lists of float
        The factors the command uses; those reported (0 for an idle task);
        the headroom before each task (0 below :data:`~qpguide.saturation.IDLE_TASK`).
    saturated : bool
        A non-zero task was scaled down.
    """
    n_tasks = len(tasks)
    nc1 = -c1
    p = zeros  # the partial sum (never modified in place)
    load = 0.0  # max_j |p_j|
    saturated = False
    w = [0.0] * n_tasks
    reported = [0.0] * n_tasks
    caps = [0.0] * n_tasks
    last = n_tasks - 1
    h = -1
    for v, rate, vmax in tasks:
        h += 1
        cap = c1 - load
        caps[h] = cap if cap >= IDLE_TASK else 0.0
        if vmax == 0.0:
            continue
        if load + vmax <= c1:  # fits on every wheel whatever the signs
            alpha = 1.0
        elif load == 0.0:
            alpha = c1 / vmax
            saturated = True
        else:
            alpha = 1.0
            # Entries at rounding level (a wheel without lever arm for this task) must not
            # block the task on a wheel that sits at the bound.
            tiny = RELATIVE_ZERO * vmax
            ntiny = -tiny
            # zip without a keyword: strict= doubles its cost; both lists have N entries
            if v is None:
                for pj, g in zip(p, ja):  # noqa: B905
                    vj = g * rate
                    if vj > tiny:
                        r = (c1 - pj) / vj
                    elif vj < ntiny:
                        r = (nc1 - pj) / vj
                    else:
                        continue
                    if r < alpha:
                        alpha = r
                        if r <= 0.0:
                            break
            else:
                for pj, vj in zip(p, v):  # noqa: B905
                    if vj > tiny:
                        r = (c1 - pj) / vj
                    elif vj < ntiny:
                        r = (nc1 - pj) / vj
                    else:
                        continue
                    if r < alpha:
                        alpha = r
                        if r <= 0.0:
                            break
            if alpha < 1.0:
                saturated = True
            if alpha <= 0.0:  # < 0 from rounding only: p is within the bound
                continue
        w[h] = alpha
        if vmax >= IDLE_TASK:
            reported[h] = alpha
        if h == last:
            break
        if v is None:
            v = [g * rate for g in ja]
        if load == 0.0 and alpha == 1.0:
            p, load = v, vmax  # 0 + 1 v_j is v_j (up to the sign of a zero)
            continue
        q: list[float] = []
        load = 0.0
        for pj, vj in zip(p, v):  # noqa: B905
            z = pj + alpha * vj
            q.append(z)
            if z > load:
                load = z
            elif -z > load:
                load = -z
        p = q
    return w, reported, caps, saturated


class ExactGuidance(TaskGuidance):
    """Exact sequential priority scaling; see the module docstring.

    ``weights``: ``alpha_h``, the factor applied to task ``h`` (priority
    order), in ``[0, 1]``; 0 for an idle task (below
    :data:`~qpguide.saturation.IDLE_TASK` of the limit). ``capacities``: the
    headroom before each task, 0 below :data:`~qpguide.saturation.IDLE_TASK`.

    Parameters
    ----------
    c1 : float
        Fraction of each wheel's limit available, ``(0, 1]``.
    a_max : float, (N,) array_like or "traction", optional
        Wheel acceleration limit [rad/s^2] over the time since the previous
        command (:mod:`qpguide.limits`); ``"traction"``: the bounds of
        :func:`~qpguide.limits.traction_acceleration_limit`.
    """

    name = "exact"

    def __init__(self, robot: Robot, priority: str = "position", kr: float | ArrayLike = 2.0,
                 kphi: float = 2.0, c1: float = 1.0,
                 a_max: float | ArrayLike | str | None = None) -> None:
        super().__init__(robot, priority, kr, kphi)
        self.c1 = first_capacity(c1)
        self.accel_limit = acceleration_limit(a_max, robot)
        self.history = CommandHistory(robot.n_wheels)
        self._qmax_arr = np.array(robot.qdot_max, dtype=float)
        self._zeros = [0.0] * robot.n_wheels

    def reset(self) -> None:
        super().reset()
        self.history.reset(self.run_period)

    def describe(self) -> dict[str, Any]:
        acc = self.accel_limit
        return {**super().describe(), "c1": self.c1,
                "a_max": None if acc is None else acc.describe()}

    def command(self, t: float, pose: Sequence[float], reference: Reference
                ) -> NDArray[np.float64]:
        # The task path inline rather than through super().command, which is wrapped by the
        # finiteness check too: one check per command, not two.
        terms = self.task_terms(t, pose, reference)
        q = self._apply(self._task_weights(terms), terms)
        if self.accel_limit is None:
            return q
        elapsed = self.history.elapsed(t, "exact")
        limited = self.accel_limit.limit_change(q, self.history.qdot_prev, elapsed,
                                                self._qmax_arr)
        if limited is not q:
            self.saturated = True
            q = limited
        self.history.remember(q, t)
        return q

    def _task_weights(self, terms: Terms) -> list[float]:
        """:func:`sequential_weights` of the four tasks (:meth:`task_vectors`, with the
        translation norms formed in the loop that forms the vectors, and the heading
        tasks by their rates); sets the reports."""
        pffx, pffy, pfbx, pfby, wff, wfb, _, _ = terms
        pff: list[float] = []
        pfb: list[float] = []
        n_ff = n_fb = 0.0
        for a, b in self._rows_n:
            z = a * pffx + b * pffy
            pff.append(z)
            if z > n_ff:
                n_ff = z
            elif -z > n_ff:
                n_ff = -z
            z = a * pfbx + b * pfby
            pfb.append(z)
            if z > n_fb:
                n_fb = z
            elif -z > n_fb:
                n_fb = -z
        ginf = self._ja_inf
        # (wheel vector, or None for a heading task; its rate; its norm), priority order
        tr1: _Task = (pff, 0.0, n_ff)
        tr2: _Task = (pfb, 0.0, n_fb)
        hd1: _Task = (None, wff, abs(wff) * ginf)
        hd2: _Task = (None, wfb, abs(wfb) * ginf)
        tasks = (tr1, tr2, hd1, hd2) if self._position_first else (hd1, hd2, tr1, tr2)
        w, reported, caps, self.saturated = sequential_weights(tasks, self.c1, self._zeros,
                                                               self._ja_n)
        self.weights = tuple(reported)
        self.capacities = tuple(caps)
        return w
