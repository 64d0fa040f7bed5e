"""What an MPC solve returns, and the interface both solver backends implement."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["Plan", "PlanSolver", "SolveRequest"]

if TYPE_CHECKING:
    from qpguide.guidance.mpc.problem import Preview

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SolveRequest:
    """One MPC problem instance: the current pose ``x_0`` [m, m, rad], the parameter vector
    ``p`` and the bounds ``lo``, ``hi`` of ``C z`` of
    :class:`~qpguide.guidance.mpc.problem.MPCProblem`, the twists to linearise about or
    start from (``guess``, (H, 3): the previous plan shifted to now, else the feed-forward
    plan), the wall time allowed for the whole solve [s] and the reference on the grid
    (``preview``: the decoupled rows need it)."""

    pose: tuple[float, float, float]
    p: Array
    lo: Array
    hi: Array
    guess: Array
    time_limit: float | None = None
    preview: Preview | None = None


@dataclass(frozen=True)
class Plan:
    """An MPC solution.

    Attributes
    ----------
    ok : bool
        The solver reported success (and met its time limit).
    status : str
        The solver's own status (of the failing stage when not ``ok``).
    twists, poses : (H, 3) arrays
        ``u_0..u_{H-1}`` [m/s, m/s, rad/s] and the predicted ``x_1..x_H`` [m, m, rad].
    costs : mapping of str to float
        ``J_position``, ``J_heading``, ``J_rate`` of the solution.
    iterations : int
        Solver iterations over all stages (QP, SQP or interior-point).
    solves : int
        Number of solver calls (1, or more in the lexicographic mode).
    high_bound : float
        Lexicographic mode: the bound ``(1 + tol) J_high* + atol`` put on the
        high-priority cost (``nan`` in the weighted mode).
    """

    ok: bool
    status: str
    twists: Array
    poses: Array
    costs: Mapping[str, float] = field(default_factory=dict)
    iterations: int = 0
    solves: int = 0
    high_bound: float = float("nan")


class PlanSolver(Protocol):
    """A backend: built once for a problem, called once per guidance step."""

    def solve(self, request: SolveRequest) -> Plan: ...

    def reset(self) -> None:
        """Forget warm-start data."""
