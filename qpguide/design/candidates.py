"""Candidate designs as study runs ``<candidate id>.<run id of the scenario>``: the id
hashes the (rounded) values, so a resumed design finds the runs already stored."""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Mapping, Sequence
from dataclasses import replace

from qpguide.design.schema import GAINS, Problem
from qpguide.guidance.registry import controller_class
from qpguide.studies.expand import RunSpec
from qpguide.studies.schema import Study

__all__ = ["candidate_id", "candidate_specs", "problem_specs", "baseline_values",
           "scenario_name"]

Values = Mapping[str, float]


def candidate_id(values: Values) -> str:
    """``"d"`` and 10 hex digits of the SHA-256 of the values (by name, as JSON)."""
    text = json.dumps({k: float(values[k]) for k in sorted(values)}, sort_keys=True)
    return "d" + hashlib.sha256(text.encode()).hexdigest()[:10]


def scenario_name(run_id: str) -> str:
    """The scenario of a candidate's run: the run id without the candidate id."""
    head, _, rest = run_id.partition(".")
    return rest if head.startswith("d") and rest else run_id


def problem_specs(specs: Sequence[RunSpec], problem: Problem) -> list[RunSpec]:
    """The study's runs of ``problem``: its controller label under its priority."""
    return [s for s in specs if s.controller.label == problem.controller.label
            and s.priority == problem.priority]


def candidate_specs(base: Sequence[RunSpec], problem: Problem, values: Values
                    ) -> list[RunSpec]:
    """The runs of the candidate ``values`` on every scenario of ``base``: ``kr`` and
    ``kphi`` replace the run's gains, the other variables are controller options."""
    cid = candidate_id(values)
    by_name = {v.name: v for v in problem.variables}
    options = {k: by_name[k].option(v) for k, v in values.items() if k not in GAINS}
    out = []
    for spec in base:
        ctrl = spec.controller.model_copy(
            update={"options": {**spec.controller.options, **options}})
        out.append(replace(spec, run_id=f"{cid}.{spec.run_id}",
                           kr=float(values["kr"]) if "kr" in values else spec.kr,
                           kphi=float(values["kphi"]) if "kphi" in values else spec.kphi,
                           controller=ctrl))
    return out


def baseline_values(study: Study, problem: Problem) -> dict[str, float] | None:
    """The study's own values of the variables (its gains, the controller's options or
    their defaults); ``None`` when one has none (a matrix ``kr``, an option without a
    default)."""
    params = inspect.signature(controller_class(problem.controller.name).__init__).parameters
    out: dict[str, float] = {}
    for v in problem.variables:
        if v.name == "kr":
            if not isinstance(study.kr, int | float):
                return None
            out["kr"] = float(study.kr)
        elif v.name == "kphi":
            out["kphi"] = float(study.kphi)
        elif v.name in problem.controller.options:
            out[v.name] = float(problem.controller.options[v.name])
        else:
            default = params[v.name].default
            if not isinstance(default, int | float) or isinstance(default, bool):
                return None
            out[v.name] = float(default)
    return out
