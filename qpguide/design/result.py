"""What :func:`qpguide.design.tune` returns: the best design of each problem, and its path."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpguide.design.evaluate import SEARCH_ROLES, Evaluation
from qpguide.design.schema import Problem
from qpguide.errors import StudyError

__all__ = ["ProblemResult", "DesignResult", "InfeasibleDesignError", "in_bounds"]


def in_bounds(problem: Problem, values: Mapping[str, float]) -> bool:
    """Whether ``values`` lie in the problem's search space (bounds, whole numbers)."""
    for v in problem.variables:
        x = values.get(v.name)
        if x is None or not v.lo <= x <= v.hi or (v.integer and x != round(x)):
            return False
    return True


@dataclass
class ProblemResult:
    """The outcome of one problem (a controller label under one priority).

    Attributes
    ----------
    best : dict or None
        Variable name -> value of the best feasible design (``None``: none is feasible),
        with its aggregated ``objective`` (``nan`` without one) and ``best_evaluation``.
    baseline : Evaluation or None
        The study's own values of the variables.
    history : list of Evaluation
        Every evaluation, in order.
    pareto : list of Evaluation
        The non-dominated feasible designs (with ``[design.pareto]``).
    sensitivity : dict
        Variable name -> its sweep through ``sensitivity_center`` (the best design, unless
        the last of the ``sensitivity_rounds`` found a better one; ``None`` without sweeps).
    tuned_study : Path or None
        The study file that runs the best design.
    """

    problem: Problem
    best: dict[str, float] | None
    objective: float
    best_evaluation: Evaluation | None
    baseline: Evaluation | None
    history: list[Evaluation]
    pareto: list[Evaluation] = field(default_factory=list)
    sensitivity: dict[str, list[Evaluation]] = field(default_factory=dict)
    tuned_study: Path | None = None
    sensitivity_center: Evaluation | None = None
    sensitivity_rounds: int = 0

    @property
    def key(self) -> str:
        return self.problem.key

    @property
    def scenarios(self) -> list[dict[str, Any]]:
        """The metrics-table rows of the best design, one per scenario."""
        return list(self.best_evaluation.rows) if self.best_evaluation else []

    @property
    def convergence(self) -> list[dict[str, Any]]:
        """Per batch of the optimiser (roles :data:`~qpguide.design.evaluate.SEARCH_ROLES`
        only): its evaluations so far, feasible so far (in the search space), and the best
        feasible objective so far (``nan`` while none is feasible)."""
        out = []
        best = math.inf
        n = n_ok = 0
        searched = [e for e in self.history if e.role in SEARCH_ROLES]
        for b in sorted({e.batch for e in searched}):
            for e in searched:
                if e.batch != b:
                    continue
                n += 1
                if e.feasible and in_bounds(self.problem, e.values):
                    n_ok += 1
                    best = min(best, e.objective)
            roles = sorted({e.role for e in searched if e.batch == b})
            out.append({"batch": b, "role": "+".join(roles), "evaluations": n,
                        "feasible": n_ok, "best": best if math.isfinite(best) else math.nan})
        return out


@dataclass
class DesignResult:
    """The result of :func:`qpguide.design.tune`.

    With one problem it answers :attr:`best`, :attr:`objective`, :attr:`history` and
    :attr:`scenarios` directly; with several, index it (``result["sigma.position"]``).

    Attributes
    ----------
    problems : dict
        Problem key -> :class:`ProblemResult`, in the design's order.
    wall_time : float
        [s].
    executed, reused : int
        Runs simulated by this invocation, and read back from the design folder.
    """

    study: str
    folder: Path
    problems: dict[str, ProblemResult]
    wall_time: float = 0.0
    executed: int = 0
    reused: int = 0

    def __getitem__(self, key: str) -> ProblemResult:
        try:
            return self.problems[key]
        except KeyError:
            raise KeyError(f"no problem {key!r}; the design has {', '.join(self.problems)}"
                           ) from None

    def _only(self) -> ProblemResult:
        if len(self.problems) != 1:
            raise StudyError(f"design '{self.study}' has {len(self.problems)} problems "
                             f"({', '.join(self.problems)}): use result[KEY].best, .objective, "
                             ".history, .scenarios")
        return next(iter(self.problems.values()))

    @property
    def best(self) -> dict[str, float] | None:
        return self._only().best

    @property
    def objective(self) -> float:
        return self._only().objective

    @property
    def history(self) -> list[Evaluation]:
        return self._only().history

    @property
    def scenarios(self) -> list[dict[str, Any]]:
        return self._only().scenarios


class InfeasibleDesignError(StudyError):
    """No evaluated candidate of a problem satisfies the constraints in every scenario;
    ``result`` holds the design as far as it went (its folder is written)."""

    def __init__(self, message: str, result: DesignResult | None = None) -> None:
        super().__init__(message)
        self.result = result
