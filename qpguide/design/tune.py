"""``tune``: solve every problem of a study's ``[design]`` and write the design folder.

Per problem: the study's own values (the baseline) with the optimiser's first batch, the
search, the epsilon levels of ``[design.pareto]``, then the sensitivity sweeps through the
best design. Every run is stored in ``<design>/evaluations/`` like a study run, so a
second invocation reads them back, and the seeded optimiser proposes the same candidates.
The problems are searched side by side (:mod:`qpguide.design.lockstep`).
"""

from __future__ import annotations

import contextlib
import functools
import math
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from qpguide.design.candidates import baseline_values, problem_specs
from qpguide.design.evaluate import Evaluation, Evaluator, Request
from qpguide.design.folder import write_design_folder
from qpguide.design.lockstep import run_side_by_side
from qpguide.design.optimizers import de_candidates, differential_evolution_search, grid_search
from qpguide.design.pareto import best_of, epsilon_levels, nondominated
from qpguide.design.result import DesignResult, InfeasibleDesignError, ProblemResult, in_bounds
from qpguide.design.schema import DesignSpec, Problem, parse_design
from qpguide.design.sensitivity import sweep_through_best
from qpguide.design.writeback import write_tuned_study
from qpguide.errors import StudyError
from qpguide.results.design import EVALUATIONS_FOLDER, DesignFolder
from qpguide.studies.expand import RunSpec, expand
from qpguide.studies.runner import EXECUTORS, run_specs, worker_pool
from qpguide.studies.schema import Study, load_study

__all__ = ["tune", "default_folder", "design_runs", "check_design_size", "MAX_DESIGN_RUNS",
           "MEASURE_ABOVE", "MAX_DESIGN_SECONDS"]

MAX_DESIGN_RUNS = 1_000_000
"""Most runs a design may simulate (candidates x the scenarios of each): refused before
anything runs, without measuring (:func:`check_design_size`)."""

MEASURE_ABOVE = 20_000
"""Above this many runs a design's time is estimated from one run measured first."""

MAX_DESIGN_SECONDS = 48 * 3600.0
"""Longest estimated wall time of a design accepted (:func:`check_design_size`)."""

Log = Callable[[str], None]


def default_folder(study: Study) -> Path:
    """``results/<study name>``, as for ``qpguide run``."""
    return Path("results") / study.name


@contextlib.contextmanager
def _workers(executor: str, jobs: int, scheduler: str | None) -> Iterator[dict[str, Any]]:
    """What every batch runs on, started once for the whole design: a process pool
    (:func:`~qpguide.studies.runner.worker_pool`) or a local Dask cluster."""
    if executor == "process" and jobs > 1:
        with worker_pool(jobs) as pool:
            yield {"scheduler": scheduler, "pool": pool}
        return
    if executor != "dask" or scheduler not in (None, "", "local"):
        yield {"scheduler": scheduler}
        return
    try:
        from distributed import LocalCluster
    except ImportError:
        raise StudyError("--executor dask needs the distributed package "
                         "(pip install 'dask[distributed]')") from None
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    try:
        yield {"scheduler": str(cluster.scheduler_address)}
    finally:
        cluster.close()


def tune(study: Study | str | Path, out: str | Path | None = None, *, jobs: int = 1,
         executor: str = "process", scheduler: str | None = None, progress: bool = False,
         fresh: bool = False, log: Log | None = None) -> DesignResult:
    """Tune the ``[design]`` of ``study``: search, store every evaluation, write the folder.

    Parameters
    ----------
    study : Study, str or Path
        A loaded study, or the path of a study file, with a ``[design]`` table
        (:mod:`qpguide.design.schema`).
    out : str or Path, optional
        The design folder (default ``results/<study name>``); an existing one
        is resumed: its stored runs are reused.
    jobs, executor, scheduler, progress, fresh
        As for :func:`qpguide.studies.runner.run_study` (``progress``: the
        runner's progress display, per batch).
    log : callable, optional
        Called with one line per batch (problem, batch, best so far).

    Raises
    ------
    StudyError
        A bad study or ``[design]`` section, naming the file, the field and
        the fix.
    InfeasibleDesignError
        No candidate of some problem satisfies the constraints in every
        scenario; the folder is written first, and the error names the
        closest candidate and the constraints it violates.
    """
    t0 = time.perf_counter()
    if not isinstance(study, Study):
        study = load_study(study)
    design = parse_design(study)
    if executor not in EXECUTORS:
        raise StudyError(f"--executor: unknown value {executor!r}; use one of "
                         f"{', '.join(EXECUTORS)}")
    folder = Path(out) if out is not None else default_folder(study)
    DesignFolder(folder)  # refuses a symbolic link at evaluations/ or tuned/
    specs = expand(study)
    base = {p.key: problem_specs(specs, p) for p in design.problems}
    for p in design.problems:
        if not base[p.key]:
            raise StudyError(f"{study.source}: field 'design.controller': controller "
                             f"'{p.controller.label}' has no run under {p.priority} priority "
                             "(fix: list it in the plants' 'controllers', or its priority "
                             "in 'priorities')")
    check_design_size(study, design, base, jobs)
    problems: dict[str, ProblemResult] = {}
    with _workers(executor, jobs, scheduler) as workers:
        evaluator = Evaluator(study, design, base, folder / EVALUATIONS_FOLDER,
                              {"jobs": jobs, "executor": executor, **workers,
                               "progress": progress, "fresh": fresh},
                              on_batch=_logger(log) if log is not None else None)
        solvers = [functools.partial(_solve, study, design, p, evaluator)
                   for p in design.problems]
        for pr in run_side_by_side(solvers, evaluator.evaluate):
            problems[pr.key] = pr
        _consolidate(study, evaluator.specs, folder / EVALUATIONS_FOLDER)
    for p in design.problems:
        pr = problems[p.key]
        if pr.best is not None:
            target = folder / "tuned" / f"{study.name}_{p.controller.label}_{p.priority}.toml"
            pr.tuned_study = write_tuned_study(study.text, study.source, target, p, pr.best)
    wall = time.perf_counter() - t0
    result = DesignResult(study.name, folder, problems, wall, evaluator.executed,
                          evaluator.reused)
    timing = {"wall_time": wall, "executor": executor, "jobs": jobs,
              "executed": evaluator.executed, "reused": evaluator.reused,
              "evaluations": sum(len(p.history) for p in problems.values()),
              "runs": len({s.run_id for s in evaluator.specs})}
    write_design_folder(result, design, study, timing)
    for pr in problems.values():
        if pr.best is None:
            raise InfeasibleDesignError(_infeasible(study, design, pr), result)
    return result


def design_runs(design: DesignSpec, base: Mapping[str, list[RunSpec]]) -> tuple[int, str]:
    """Most runs the differential evolution of ``design`` simulates (every problem's
    searches, with the epsilon levels of ``[design.pareto]``), and how they are counted;
    ``(0, "")`` for a grid (capped by :data:`~qpguide.design.schema.MAX_GRID`)."""
    opt = design.optimizer
    if opt.method == "grid":
        return 0, ""
    total = 0
    parts = []
    for p in design.problems:
        n_vars = len(p.variables)
        searches = de_candidates(n_vars, opt.popsize, opt.maxiter)
        how = f"popsize {opt.popsize} x {n_vars} variables x (maxiter {opt.maxiter} + 1)"
        if design.pareto is not None and design.pareto.method == "epsilon":
            searches += design.pareto.points * de_candidates(n_vars, opt.popsize,
                                                             design.pareto.maxiter)
            how += (f" + {design.pareto.points} epsilon levels x (pareto maxiter "
                    f"{design.pareto.maxiter} + 1) generations")
        total += searches * len(base[p.key])
        parts.append(f"{p.key}: {searches} candidates ({how}) x {len(base[p.key])} scenarios")
    return total, "; ".join(parts)


def check_design_size(study: Study, design: DesignSpec, base: Mapping[str, list[RunSpec]],
                      jobs: int) -> None:
    """Refuse a design whose differential evolution is too large, before anything runs:
    over :data:`MAX_DESIGN_RUNS` runs, or, timed by one run above :data:`MEASURE_ABOVE`,
    over :data:`MAX_DESIGN_SECONDS` on ``jobs`` workers.

    Raises
    ------
    StudyError
        Naming the study file, the estimate and the fix.
    """
    runs, how = design_runs(design, base)
    fix = ("fix: a smaller [design.optimizer] popsize or maxiter, fewer variables or "
           "scenarios, or the grid")
    if runs > MAX_DESIGN_RUNS:
        raise StudyError(f"{study.source}: field 'design.optimizer': the differential "
                         f"evolution evaluates up to {runs} runs ({how}), more than the "
                         f"{MAX_DESIGN_RUNS} evaluations a design may take at most; {fix}")
    if runs <= MEASURE_ABOVE:
        return
    from qpguide.studies.execute import execute

    first = next(iter(base.values()))[0]
    t0 = time.perf_counter()
    execute(first)
    per_run = time.perf_counter() - t0
    seconds = runs * per_run / max(jobs, 1)
    if seconds > MAX_DESIGN_SECONDS:
        raise StudyError(f"{study.source}: field 'design.optimizer': the differential "
                         f"evolution evaluates up to {runs} runs ({how}); one run measured "
                         f"{per_run:.3g} s, so the design would take about "
                         f"{seconds / 3600:.3g} h on {jobs} workers, more than "
                         f"{MAX_DESIGN_SECONDS / 3600:.3g} h; {fix}")


def _logger(log: Log) -> Callable[[list[Evaluation]], None]:
    best: dict[str, float] = {}

    def on_batch(new: list[Evaluation]) -> None:
        by_problem: dict[str, list[Evaluation]] = {}
        for e in new:
            by_problem.setdefault(e.problem, []).append(e)
        for key, evs in by_problem.items():
            ok = [e for e in evs if e.feasible and math.isfinite(e.objective)]
            if ok:
                best[key] = min(best.get(key, math.inf), min(e.objective for e in ok))
            so_far = best.get(key, math.nan)
            roles = "+".join(dict.fromkeys(e.role for e in evs))
            log(f"{key}: batch {evs[0].batch} ({roles}): {len(evs)} candidates, "
                f"{len(ok)} feasible; best so far {so_far:.6g}")

    return on_batch


def _solve(study: Study, design: DesignSpec, problem: Problem, ev: Evaluator,
           submit: Callable[[list[Request]], list[Evaluation]]) -> ProblemResult:
    """Search one problem; ``submit`` evaluates a batch (:func:`run_side_by_side`)."""
    pending: list[Request] = []
    start = baseline_values(study, problem)
    if start is not None:
        pending.append((problem, start, "baseline"))

    def batch_of(role: str) -> Callable[[list[dict[str, float]]], list[Evaluation]]:
        def batch(cands: list[dict[str, float]]) -> list[Evaluation]:
            requests: list[Request] = [*pending, *((problem, c, role) for c in cands)]
            pending.clear()
            return submit(requests)[len(requests) - len(cands):]
        return batch

    n_cons = len(design.constraints)
    if design.optimizer.method == "grid":
        grid_search(problem, batch_of("search"), design.optimizer)
    else:
        differential_evolution_search(problem, batch_of("search"), design.optimizer, n_cons)
    history = ev.history[problem.key]

    def searchable() -> list[Evaluation]:
        return [e for e in history if in_bounds(problem, e.values)]

    found = best_of(searchable())
    if found is not None and design.pareto is not None and design.pareto.method == "epsilon":
        for level in epsilon_levels(nondominated(searchable()), design.pareto.points):
            def extra(e: Evaluation, level: float = level) -> float:
                s = e.score.second
                return math.inf if s is None else max(0.0, float(s) - level)
            differential_evolution_search(problem, batch_of("pareto"), design.optimizer,
                                          n_cons, maxiter=design.pareto.maxiter, extra=extra)
        found = best_of(searchable())
    sweeps = None
    if found is not None:
        sweeps = sweep_through_best(problem, found, design.sensitivity,
                                    batch_of("sensitivity"), lambda: best_of(searchable()))
        found = sweeps.best
    baseline = None
    if start is not None:
        baseline = next(e for e in history if e.values == start)
    front = nondominated(searchable()) if design.pareto is not None else []
    return ProblemResult(problem, dict(found.values) if found else None,
                         found.objective if found else math.nan, found, baseline,
                         list(history), front, sweeps.by_variable if sweeps else {},
                         sensitivity_center=sweeps.center if sweeps and sweeps.rounds else None,
                         sensitivity_rounds=sweeps.rounds if sweeps else 0)


def _consolidate(study: Study, specs: list[RunSpec], folder: Path) -> None:
    """One last runner call over every run evaluated (all stored already, so nothing is
    simulated): the evaluations folder's metrics table and provenance then cover them all."""
    unique = sorted({s.run_id: s for s in specs}.values(), key=lambda s: s.run_id)
    if unique:
        run_specs(study, unique, folder, jobs=1, executor="serial", progress=False)


def _infeasible(study: Study, design: DesignSpec, pr: ProblemResult) -> str:
    p = pr.problem
    closest = min(pr.history, key=lambda e: (len(e.score.errors), e.score.violation, e.index),
                  default=None)
    if closest is None:
        detail = "nothing was evaluated"
    elif closest.score.errors:
        detail = f"every candidate has failed runs, e.g. {closest.score.errors[0]}"
    else:
        broken = [f"'{k}' in {len(v)} of {len(closest.rows)} scenarios (e.g. {v[0]})"
                  for k, v in closest.score.failing.items() if v]
        values = ", ".join(f"{k} = {v:.4g}" for k, v in closest.values.items())
        detail = (f"the closest, {values}, violates "
                  f"{'; '.join(broken) or 'the constraints'}")
    return (f"{study.source}: field 'design.constraints': no candidate of {p.key} satisfies "
            f"the constraints in every scenario ({len(pr.history)} evaluated); {detail} "
            "(fix: widen [design.variables], relax or drop the constraint, or change the "
            "scenarios)")
