"""The documents of a design folder (:class:`qpguide.results.design.DesignFolder` writes
and reads them) made from a :class:`~qpguide.design.result.DesignResult`."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qpguide.design.evaluate import Evaluation
from qpguide.design.result import DesignResult, ProblemResult
from qpguide.design.schema import DesignSpec, Objective
from qpguide.results.design import DesignFolder
from qpguide.results.provenance import invocation_record, run_provenance, stored_timing
from qpguide.studies.schema import Study
from qpguide.util import provenance

__all__ = ["write_design_folder"]


def _objective(o: Objective) -> dict[str, Any]:
    return {"metric": o.metric, "aggregate": o.aggregate, "q": o.q, "text": o.describe()}


def evaluation_record(ev: Evaluation) -> dict[str, Any]:
    """One evaluation as JSON (without its rows)."""
    s = ev.score
    return {"problem": ev.problem, "candidate": ev.candidate, "role": ev.role,
            "batch": ev.batch, "index": ev.index, "values": ev.values,
            "objective": s.objective, "second": s.second, "feasible": s.feasible,
            "violation": s.violation, "violations": s.violations,
            "failing": {k: v for k, v in s.failing.items() if v}, "errors": s.errors}


def _summary(ev: Evaluation | None) -> dict[str, Any] | None:
    return None if ev is None else {**evaluation_record(ev), "scenarios": ev.rows}


def _problem(pr: ProblemResult, root: Path) -> dict[str, Any]:
    p = pr.problem
    return {
        "key": p.key, "label": p.controller.label, "controller": p.controller.name,
        "priority": p.priority, "options": p.controller.options,
        "variables": [{"name": v.name, "lo": v.lo, "hi": v.hi, "scale": v.scale,
                       "integer": v.integer} for v in p.variables],
        "status": "ok" if pr.best is not None else "infeasible",
        "best": pr.best, "objective": pr.objective,
        "best_evaluation": _summary(pr.best_evaluation),
        "baseline": _summary(pr.baseline),
        "evaluations": len(pr.history),
        "convergence": pr.convergence,
        "pareto": [e.candidate for e in pr.pareto],
        "sensitivity": {k: [e.candidate for e in v] for k, v in pr.sensitivity.items()},
        "sensitivity_center": (pr.sensitivity_center.candidate
                               if pr.sensitivity_center is not None else None),
        "sensitivity_rounds": pr.sensitivity_rounds,
        "tuned_study": (pr.tuned_study.relative_to(root).as_posix()
                        if pr.tuned_study is not None else None),
    }


def _csv(records: list[dict[str, Any]]) -> str:
    names = sorted({k for r in records for k in r["values"]})
    cols = ["problem", "candidate", "role", "batch", "index", *names, "objective", "second",
            "feasible", "violation", "failing"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in records:
        row = {k: r[k] for k in cols if k in r and k != "failing"}
        row.update({k: r["values"].get(k, "") for k in names})
        row["objective"] = repr(float(r["objective"]))
        row["second"] = "" if r["second"] is None else repr(float(r["second"]))
        row["feasible"] = "true" if r["feasible"] else "false"
        row["violation"] = repr(float(r["violation"]))
        row["failing"] = "; ".join(f"{k}: {len(v)}" for k, v in r["failing"].items())
        w.writerow(row)
    return buf.getvalue()


def write_design_folder(result: DesignResult, design: DesignSpec, study: Study,
                        timing: Mapping[str, Any]) -> list[Path]:
    """Write ``design.json``, ``evaluations.json`` and ``evaluations.csv``; the files.

    ``timing`` goes into ``design.json`` with this invocation's provenance, unless it
    simulated no run and the folder has a ``timing`` already (a rerun that reuses every
    run leaves the files as they were).
    """
    root = result.folder
    stored = stored_timing(lambda: DesignFolder(root).doc.get("timing"))
    if timing.get("executed") or not stored:
        stamp = run_provenance(provenance.environment(study.seed))
        stored = invocation_record(timing, stamp, stored)
    records = [evaluation_record(e) for pr in result.problems.values() for e in pr.history]
    doc = {
        "study": {"name": study.name, "description": study.description,
                  "source": str(study.source), "duration": study.duration, "dt": study.dt,
                  "position_tol": study.position_tol, "heading_tol": study.heading_tol,
                  "order_margin": study.order_margin},
        "objective": _objective(design.objective),
        "constraints": [c.text for c in design.constraints],
        "optimizer": {k: getattr(design.optimizer, k) for k in
                      ("method", "seed", "maxiter", "popsize", "tol", "init", "points")},
        "pareto": None if design.pareto is None or design.second is None else {
            **_objective(design.second), "method": design.pareto.method,
            "points": design.pareto.points, "maxiter": design.pareto.maxiter},
        "sensitivity": {"points": design.sensitivity.points, "span": design.sensitivity.span},
        "timing": stored,
        "problems": [_problem(pr, root) for pr in result.problems.values()],
    }
    return DesignFolder(root).write(doc, records, _csv(records))
