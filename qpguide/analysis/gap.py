"""Why the paper's law is conservative: one step of ``sigma`` beside ``exact``.

The capacities of eq. (34), ``c_{h+1} = c_h - alpha_h ||qdot_h||_inf``, book every task
as if it loaded the same wheel; when the norms sit on different wheels, or the tasks have
opposite signs there, the partial sum is far inside the bound (eq. (35)) and the lower
tasks are scaled down although a wheel still has room.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpguide.guidance.exact import ExactGuidance
from qpguide.guidance.registry import make_controller
from qpguide.guidance.sigma_law import SigmaGuidance
from qpguide.references import Reference, RefSample
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult

__all__ = ["GapStep", "explain_step", "largest_gap"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GapStep:
    """One step of ``sigma`` and ``exact`` from the same state, at ``t`` [s] and ``pose``
    ``(x, y, phi)`` [m, m, rad].

    Wheel speeds are fractions of each wheel's limit, tasks in priority order: ``tasks``
    (4, N) are ``qdot_h / qdot_max``, ``norms`` their infinity norms on ``norm_wheels``
    (0-based); the weights and capacities are eqs. (31)-(34) and ``exact``'s ratio test;
    ``sigma_partial`` (4, N) is ``sum_{k<=h} alpha_k qdot_k`` (what the wheels carry after
    task ``h``), ``sigma_partial_load`` its norm per row, ``sigma_booked_load`` what eq.
    (34) books, ``sum_{k<=h} alpha_k ||qdot_k||_inf``; ``*_load`` (N,) are ``|qdot_j| /
    qdot_max_j`` of each law's command (``lexqp``'s if requested).
    """

    t: float
    pose: tuple[float, float, float]
    priority: str
    task_names: tuple[str, ...]
    tasks: Array
    norms: Array
    norm_wheels: tuple[int, ...]
    sigma_weights: Array
    sigma_capacities: Array
    exact_weights: Array
    exact_capacities: Array
    sigma_partial: Array
    sigma_partial_load: Array
    sigma_booked_load: Array
    sigma_load: Array
    exact_load: Array
    lexqp_load: Array | None = None

    @property
    def sigma_bound_use(self) -> float:
        """Fraction of the wheel-speed bound ``sigma``'s command uses (most loaded wheel)."""
        return float(self.sigma_load.max())

    @property
    def exact_bound_use(self) -> float:
        """Fraction of the bound ``exact``'s command uses."""
        return float(self.exact_load.max())

    @property
    def weight_gain(self) -> Array:
        """``exact`` weights minus ``sigma`` weights (>= 0 component-wise)."""
        return self.exact_weights - self.sigma_weights

    def describe(self) -> str:
        """A wheel-by-wheel account of the step, for reports."""
        n = self.tasks.shape[1]
        x, y, phi = self.pose
        head = (f"t = {self.t:.2f} s, pose = ({x:.3f} m, {y:.3f} m, {math.degrees(phi):.1f} deg), "
                f"{self.priority} priority; wheel speeds in units of each wheel's limit")
        wheels = "".join(f"{'wheel ' + str(j + 1):>9s}" for j in range(n))
        lines = [head, "", f"{'task':<14s}{wheels}   ||.||_inf  on wheel"]
        for h, name in enumerate(self.task_names):
            row = "".join(_cell(v) for v in self.tasks[h])
            lines.append(f"{name:<14s}{row}   {self.norms[h]:9.3f}  {self.norm_wheels[h] + 1:>8d}")
        lines += ["", f"{'task':<14s}{'sigma c_h':>10s}{'sigma a_h':>10s}{'booked':>9s}"
                  f"{'carried':>9s}{'exact c_h':>11s}{'exact a_h':>10s}"]
        for h, name in enumerate(self.task_names):
            lines.append(
                f"{name:<14s}{self.sigma_capacities[h]:10.3f}{self.sigma_weights[h]:10.3f}"
                f"{self.sigma_booked_load[h]:9.3f}{self.sigma_partial_load[h]:9.3f}"
                f"{self.exact_capacities[h]:11.3f}{self.exact_weights[h]:10.3f}")
        loads = [("sigma", self.sigma_load), ("exact", self.exact_load)]
        if self.lexqp_load is not None:
            loads.append(("lexqp", self.lexqp_load))
        lines += ["", f"{'command':<14s}{wheels}   bound used"]
        for name, load in loads:
            lines.append(f"{name:<14s}{''.join(_cell(v) for v in load)}   {load.max():10.3f}")
        lines += ["", self._verdict()]
        return "\n".join(lines)

    def _verdict(self) -> str:
        gain = self.weight_gain
        later = [h for h in range(len(self.task_names)) if gain[h] > 1e-9]
        if not later:
            return "sigma and exact give the same weights here: no gap at this step."
        k = later[0]
        if k == 0:  # both give alpha_1 = min(1, c1 / ||qdot_1||): cannot happen
            return "the first task is scaled differently: this contradicts eq. (34)."
        name = self.task_names[k]
        p = self.sigma_partial[k - 1]
        jp = int(np.argmax(np.abs(p)))
        jv = self.norm_wheels[k]
        booked = self.sigma_booked_load[k - 1]
        assumed = math.copysign(booked, self.tasks[k, jv])
        why = (f"the tasks above it carry {self.sigma_partial_load[k - 1]:.3f} of the limit "
               f"(wheel {jp + 1}) while eq. (34) books {booked:.3f}; '{name}' peaks at "
               f"{self.tasks[k, jv]:+.3f} on wheel {jv + 1}, where the load already there is "
               f"{p[jv]:+.3f}, not {assumed:+.3f} as the capacity c_h assumes")
        tail = ", ".join(f"{self.sigma_weights[h]:.3f} vs {self.exact_weights[h]:.3f}"
                         for h in range(k, len(self.task_names)))
        return (f"first gap at '{name}': {why}. Weights from there on, sigma vs exact: "
                f"{tail}. After all tasks eq. (34) has booked {self.sigma_booked_load[-1]:.3f} "
                f"while sigma's command uses {self.sigma_bound_use:.3f} of the bound "
                f"(exact: {self.exact_bound_use:.3f}).")


def _cell(v: float) -> str:
    """``v`` in a 9-wide column with 3 decimals, without a sign on a rounded zero."""
    return f"{round(float(v), 3) + 0.0:9.3f}"


def _fixed(sample: RefSample) -> Reference:
    def ref(t: float) -> RefSample:
        return sample
    return ref


def explain_step(robot: Robot, pose: Sequence[float], sample: RefSample,
                 priority: str = "position", kr: float | ArrayLike = 2.0, kphi: float = 2.0,
                 t: float = 0.0, with_lexqp: bool = True) -> GapStep:
    """Lay out one step of ``sigma`` and ``exact`` from ``pose`` (``(x, y, phi)`` [m, m,
    rad]) on the reference ``sample``, at the reported time ``t`` [s]; ``priority``,
    ``kr``, ``kphi`` as for :func:`~qpguide.guidance.registry.make_controller`;
    ``with_lexqp``: also the wheel loads of ``lexqp``."""
    ref = _fixed(sample)
    sig = SigmaGuidance(robot, priority, kr, kphi)
    ex = ExactGuidance(robot, priority, kr, kphi)
    qmax = robot.qdot_max
    q_sigma = sig.command(t, pose, ref) / qmax
    q_exact = ex.command(t, pose, ref) / qmax
    terms = sig.task_terms(t, pose, ref)
    tasks = np.array(sig.task_vectors(terms), dtype=float)
    norms = np.max(np.abs(tasks), axis=1)
    ws = np.array(sig.weights)
    partial = np.cumsum(ws[:, None] * tasks, axis=0)
    lex = None
    if with_lexqp:
        lq = make_controller("lexqp", robot, priority, kr, kphi)
        lex = np.abs(lq.command(t, pose, ref) / qmax)
    return GapStep(
        t=float(t), pose=(float(pose[0]), float(pose[1]), float(pose[2])), priority=priority,
        task_names=tuple(sig.task_names), tasks=tasks, norms=norms,
        norm_wheels=tuple(int(j) for j in np.argmax(np.abs(tasks), axis=1)),
        sigma_weights=ws, sigma_capacities=np.array(sig.capacities),
        exact_weights=np.array(ex.weights), exact_capacities=np.array(ex.capacities),
        sigma_partial=partial, sigma_partial_load=np.max(np.abs(partial), axis=1),
        sigma_booked_load=np.cumsum(ws * norms),
        sigma_load=np.abs(q_sigma), exact_load=np.abs(q_exact), lexqp_load=lex,
    )


def largest_gap(robot: Robot, result: SimResult, reference: Reference,
                priority: str = "position", kr: float | ArrayLike = 2.0,
                kphi: float = 2.0) -> GapStep:
    """The step of the run ``result`` (with its ``reference``) where ``exact`` uses the most
    more of the bound than ``sigma``: every state is replayed through both laws
    (``priority``, ``kr``, ``kphi`` as for :func:`~qpguide.guidance.registry.make_controller`)."""
    sig = SigmaGuidance(robot, priority, kr, kphi)
    ex = ExactGuidance(robot, priority, kr, kphi)
    qmax = robot.qdot_max
    best, best_k = -math.inf, 0
    for k in range(result.qdot_cmd.shape[0]):
        t = float(result.t[k])
        pose = tuple(float(v) for v in result.pose[k])
        gain = (float(np.max(np.abs(ex.command(t, pose, reference)) / qmax))
                - float(np.max(np.abs(sig.command(t, pose, reference)) / qmax)))
        if gain > best:
            best, best_k = gain, k
    t = float(result.t[best_k])
    pose = tuple(float(v) for v in result.pose[best_k])
    return explain_step(robot, pose, reference(t), priority, kr, kphi, t=t)
