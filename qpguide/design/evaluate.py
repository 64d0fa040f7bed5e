"""Evaluating candidate designs: a batch of candidates is one :func:`run_specs` call into
the design's ``evaluations/`` results folder, which reads stored runs back."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpguide.design.candidates import candidate_id, candidate_specs, scenario_name
from qpguide.design.schema import DesignSpec, Problem
from qpguide.design.scoring import Score, score
from qpguide.studies.expand import RunSpec
from qpguide.studies.runner import run_specs
from qpguide.studies.schema import Study

__all__ = ["Evaluation", "Evaluator", "ROLES", "SEARCH_ROLES"]

ROLES = ("baseline", "search", "sensitivity", "pareto")
"""Why a candidate was evaluated: the study's own values, the optimiser, the sweep through
the optimum, the epsilon-constraint search of the Pareto front."""

SEARCH_ROLES = ("search", "pareto")
"""The roles of the optimiser's own candidates: what a convergence history counts (not the
study's values, not the sensitivity sweeps)."""


@dataclass(frozen=True)
class Evaluation:
    """One evaluated candidate of one problem (:attr:`Problem.key`).

    ``role`` is the first of :data:`ROLES` it was asked for; ``batch`` the evaluation
    batch it was first evaluated in (for DE the generation, 0: the initial population);
    ``index`` its place among the problem's evaluations; ``rows`` its metrics-table rows,
    with ``"scenario"``: the run id without the candidate.
    """

    problem: str
    candidate: str
    values: dict[str, float]
    role: str
    batch: int
    index: int
    score: Score
    rows: list[dict[str, Any]] = field(default_factory=list, repr=False)

    @property
    def objective(self) -> float:
        return self.score.objective

    @property
    def feasible(self) -> bool:
        return self.score.feasible


Request = tuple[Problem, Mapping[str, float], str]


class Evaluator:
    """Evaluates batches of candidates of a design's problems, caching by candidate id.

    ``base``: problem key -> its scenarios (the study's runs of it); ``run_options``:
    keywords of :func:`~qpguide.studies.runner.run_specs`; ``on_batch`` is called after
    every batch with the new evaluations.
    """

    def __init__(self, study: Study, design: DesignSpec, base: Mapping[str, Sequence[RunSpec]],
                 folder: Path, run_options: Mapping[str, Any],
                 on_batch: Callable[[list[Evaluation]], None] | None = None) -> None:
        self.study = study
        self.design = design
        self.base = {k: list(v) for k, v in base.items()}
        self.folder = Path(folder)
        self.run_options = dict(run_options)
        self.on_batch = on_batch
        self.cache: dict[tuple[str, str], Evaluation] = {}
        self.history: dict[str, list[Evaluation]] = {k: [] for k in base}
        self.batches: dict[str, int] = dict.fromkeys(base, 0)
        self.specs: list[RunSpec] = []
        self.executed = 0
        self.reused = 0

    def evaluate(self, requests: Sequence[Request]) -> list[Evaluation]:
        """The evaluations of ``requests`` (problem, values, role), in order; the new ones
        in one run_specs call."""
        todo: dict[tuple[str, str], Request] = {}
        for problem, values, role in requests:
            key = (problem.key, candidate_id(values))
            if key not in self.cache and key not in todo:
                todo[key] = (problem, dict(values), role)
        if todo:
            self._run(todo)
        return [self.cache[(p.key, candidate_id(v))] for p, v, _ in requests]

    def _run(self, todo: Mapping[tuple[str, str], Request]) -> None:
        groups: list[tuple[tuple[str, str], Request, list[RunSpec]]] = []
        specs: list[RunSpec] = []
        for key, (problem, values, role) in todo.items():
            own = candidate_specs(self.base[problem.key], problem, values)
            groups.append((key, (problem, values, role), own))
            specs += own
        with warnings.catch_warnings(action="ignore"):
            outcome = run_specs(self.study, specs, self.folder, summarise=False,
                                **self.run_options)
        self.executed += outcome.executed
        self.reused += outcome.skipped
        self.specs += specs
        rows = {str(r["run_id"]): r for r in outcome.rows}
        new: list[Evaluation] = []
        touched = {problem.key for _, (problem, _, _), _ in groups}
        for key, (problem, values, role), own in groups:
            mine = [{**rows[s.run_id], "scenario": scenario_name(s.run_id)} for s in own
                    if s.run_id in rows]
            names = [str(r["scenario"]) for r in mine]
            verdict = self._score(mine, names, len(own))
            ev = Evaluation(problem.key, key[1], dict(values), role,
                            self.batches[problem.key], len(self.history[problem.key]),
                            verdict, mine)
            self.cache[key] = ev
            self.history[problem.key].append(ev)
            new.append(ev)
        for k in touched:
            self.batches[k] += 1
        if self.on_batch is not None:
            self.on_batch(new)

    def _score(self, rows: list[dict[str, Any]], names: list[str], expected: int) -> Score:
        s = self.study
        verdict = score(rows, self.design, s.duration, s.position_tol, s.heading_tol,
                        s.order_margin, names)
        if len(rows) < expected:  # a run without a record: it could not be stored
            return Score(float("inf"), verdict.second, verdict.violations, verdict.failing,
                         [*verdict.errors, f"{expected - len(rows)} runs have no record"])
        return verdict
