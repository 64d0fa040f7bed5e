"""The ``[design]`` section of a study file: what to tune, against what, under which limits.

:func:`parse_design` checks ``Study.design`` against :class:`DesignSection` (the source of
the file-format reference and ``qpguide schema design``) and against the study, whose runs
are the scenarios every candidate is evaluated on.
"""

from __future__ import annotations

import difflib
import inspect
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import Field

from qpguide.errors import StudyError
from qpguide.guidance.registry import controller_class
from qpguide.results.table import METRIC_FIELDS, STRING_COLUMNS
from qpguide.schema import (
    Bool,
    Check,
    FieldValueError,
    Int,
    Num,
    Str,
    StrList,
    Table,
    Tagged,
    at,
    field_error,
    problem,
    short,
    validate_file,
)
from qpguide.studies.schema import RANGES, ControllerSpec, Study

__all__ = ["DesignSpec", "Problem", "Variable", "Constraint", "Objective", "OptimizerSpec",
           "ParetoTable", "SensitivitySpec", "parse_design", "DesignSection", "DERIVED_METRICS",
           "NUMERIC_METRICS", "AGGREGATES", "METHODS", "MAX_GRID", "GAINS"]

DERIVED_METRICS: dict[str, tuple[str, str]] = {
    "settle_high": ("settle_position", "settle_heading"),
    "settle_low": ("settle_heading", "settle_position"),
    "iae_high": ("iae_position", "iae_heading"),
    "iae_low": ("iae_heading", "iae_position"),
}
"""Metrics of the task of high / low priority: name -> (its metric under position
priority, under heading priority)."""

NUMERIC_METRICS: tuple[str, ...] = tuple(m for m in METRIC_FIELDS if m not in STRING_COLUMNS)
"""Per-run metrics an objective or a constraint may name (besides :data:`DERIVED_METRICS`)."""
_METRICS = (*NUMERIC_METRICS, *DERIVED_METRICS)

AGGREGATES = ("max", "mean", "quantile")
METHODS = ("differential_evolution", "grid")
PARETO_METHODS = ("archive", "epsilon")
DE_INITS = ("latinhypercube", "sobol", "halton", "random")
SCALES = ("linear", "log")
GAINS = ("kr", "kphi")
"""Variables that set the run's gains; every other variable is a controller option."""

MAX_GRID = 100_000
"""Most candidates of a grid search."""

_OPS = ("<=", ">=", "==", "<", ">")
_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|==|<|>)\s*(\S+)\s*$")
_ORDER_NAMES = ("first", "order")


@dataclass(frozen=True)
class Variable:
    """A decision variable of ``[design.variables]`` (:class:`VariableTable`)."""

    name: str
    lo: float
    hi: float
    scale: str = "linear"
    integer: bool = False
    controllers: tuple[str, ...] | None = None

    def to_unit(self, value: float) -> float:
        """The value in the optimiser's coordinate (``log10`` for a log scale)."""
        return math.log10(value) if self.scale == "log" else float(value)

    def from_unit(self, u: float) -> float:
        """The value of the optimiser's coordinate ``u`` within the bounds, to 6 significant
        digits (whole for an integer): the value simulated and hashed into the candidate's id."""
        v = min(max(10.0 ** u if self.scale == "log" else float(u), self.lo), self.hi)
        if self.integer:
            return float(round(v))
        return float(f"{v:.6g}")

    def option(self, value: float) -> float:
        """``value`` as a controller option (an ``int`` for an integer variable)."""
        return int(round(value)) if self.integer else float(value)

    @property
    def unit_bounds(self) -> tuple[float, float]:
        return self.to_unit(self.lo), self.to_unit(self.hi)


@dataclass(frozen=True)
class Objective:
    """A metric aggregated over the scenarios."""

    metric: str
    aggregate: str = "max"
    q: float = 1.0

    def describe(self) -> str:
        agg = f"quantile {self.q:g}" if self.aggregate == "quantile" else self.aggregate
        return f"{agg} of {self.metric}"


@dataclass(frozen=True)
class Constraint:
    """``metric op bound`` in every scenario; ``metric == "first"``: the order constraint."""

    text: str
    metric: str
    op: str
    bound: float = math.nan

    @property
    def is_order(self) -> bool:
        return self.metric == "first"


@dataclass(frozen=True)
class Problem:
    """One tuning problem: a controller entry under one priority, with its variables."""

    controller: ControllerSpec
    priority: str
    variables: tuple[Variable, ...]

    @property
    def key(self) -> str:
        """``<label>.<priority>``: names the problem in files and tables."""
        return f"{self.controller.label}.{self.priority}"


@dataclass(frozen=True)
class DesignSpec:
    """A validated ``[design]`` section: one :class:`Problem` per controller label and
    priority; ``second``: the objective of ``pareto``; ``source``: the study file."""

    problems: tuple[Problem, ...]
    objective: Objective
    constraints: tuple[Constraint, ...]
    optimizer: OptimizerSpec
    pareto: ParetoTable | None
    second: Objective | None
    sensitivity: SensitivitySpec
    source: str


@dataclass(frozen=True)
class Metric(Check):
    """A per-run metric (:data:`NUMERIC_METRICS`) or a derived one (:data:`DERIVED_METRICS`)."""

    def check(self, v: Any) -> str:
        if not isinstance(v, str):
            raise problem(f"must be a string, got {short(v)}")
        if v in _METRICS:
            return v
        near = difflib.get_close_matches(v, _METRICS, n=1)
        hint = f"did you mean '{near[0]}'? " if near else ""
        raise problem(f"unknown metric {v!r}",
                      f"{hint}use a per-run metric: {', '.join(_METRICS)}")

    def json(self) -> dict[str, Any]:
        return {"type": "string", "enum": list(_METRICS)}


@dataclass(frozen=True)
class Bounds(Check):
    """``[lo, hi]`` with ``lo < hi``."""

    def check(self, v: Any) -> tuple[float, float]:
        if not isinstance(v, list | tuple) or len(v) != 2:
            raise problem(f"must be [lo, hi], got {short(v)}", "e.g. kr = [0.5, 8.0]")
        lo, hi = (at(Num(), x, i) for i, x in enumerate(v))
        if not lo < hi:
            raise problem(f"must have lo < hi, got [{lo:g}, {hi:g}]",
                          "give the lower bound first, and a range of positive width")
        return lo, hi

    def json(self) -> dict[str, Any]:
        return {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}


@dataclass(frozen=True)
class GridPoints(Check):
    """Grid points per variable: one number for all, or a table by variable name."""

    def check(self, v: Any) -> int | dict[str, int]:
        one = Int(2, 1000, "give 2..1000 points")
        if not isinstance(v, Mapping):
            return one.check(v)
        return {str(k): at(one, n, str(k)) for k, n in v.items()}

    def json(self) -> dict[str, Any]:
        one = Int(2, 1000).json()
        return {"anyOf": [one, {"type": "object", "additionalProperties": one}]}


_AGGREGATE = Annotated[str, Str(AGGREGATES)]
_Q = Annotated[float | None, Num(0.0, 1.0, fix="give the quantile as a fraction, e.g. 0.9")]


class VariableTable(Table):
    """A variable of ``[design.variables]`` written as a table."""

    bounds: Annotated[tuple[float, float], Bounds()] = Field(description="[lo, hi], lo < hi")
    scale: Annotated[str, Str(SCALES)] = Field(
        "linear", description="log: the optimiser searches log10 of the value")
    integer: Annotated[bool, Bool()] = Field(False, description="whole values only")
    controllers: Annotated[tuple[str, ...] | None, StrList()] = Field(
        None, description="labels of the controllers it applies to (default: all)")


class OptimizerSpec(Table):
    """``[design.optimizer]``: the search."""

    method: Annotated[str, Str(METHODS)] = Field("differential_evolution",
                                                 description="the optimiser")
    seed: Annotated[int, Int(0, 2**32 - 1, "give a seed between 0 and 2^32 - 1")] = Field(
        0, description="seed of the search")
    maxiter: Annotated[int, Int(1, 10_000, "give 1..10000 generations")] = Field(
        30, description="DE: generations after the initial population")
    popsize: Annotated[int, Int(1, 1000, "give 1..1000 members per variable")] = Field(
        15, description="DE: members per variable (scipy's popsize)")
    tol: Annotated[float, Num(0.0, 1.0, fix="give a fraction, e.g. 0.01")] = Field(
        0.01, description="DE: relative convergence tolerance")
    init: Annotated[str, Str(DE_INITS)] = Field("latinhypercube",
                                                description="DE: initial population")
    points: Annotated[int | dict[str, int], GridPoints()] = Field(
        9, description=f"grid: points per variable, or a table by variable; at most {MAX_GRID} "
                       "candidates")


class ParetoTable(Table):
    """``[design.pareto]``: a second objective (speed against effort)."""

    objective: Annotated[str, Metric()] = Field(description="the second metric")
    aggregate: _AGGREGATE = Field("max", description="over the scenarios")
    q: _Q = Field(None, description="with aggregate = \"quantile\"")
    method: Annotated[str, Str(PARETO_METHODS)] = Field(
        "archive", description="archive: the non-dominated designs among all evaluated; "
                               "epsilon: also minimise under `points` levels of the second")
    points: Annotated[int, Int(2, 50, "give 2..50 levels")] = Field(
        5, description="epsilon levels")
    maxiter: Annotated[int, Int(1, 10_000, "give 1..10000")] = Field(
        5, description="DE generations per level (epsilon)")


class SensitivitySpec(Table):
    """``[design.sensitivity]``: the objective along each variable through the best design
    found (the sweeps are re-centred on any better point a sweep finds)."""

    points: Annotated[int, Int(0, 101, "give 0 (none) or 3..101")] = Field(
        7, description="points per variable (0: none)")
    span: Annotated[float, Num(0.0, 1.0, fix="give a fraction of the range, e.g. 0.25",
                               lo_open=True)] = Field(
        0.25, description="half-width as a fraction of the variable's range (in its scale)")


class DesignSection(Table):
    """``[design]``: what to tune, against what, under which limits."""

    controller: Annotated[tuple[str, ...], StrList(nonempty=True,
                                                   fix="name a [[controller]] label")] = \
        Field(description="label of a [[controller]] entry, or a list: each is tuned on its own")
    priority: Annotated[tuple[str, ...] | None, StrList()] = Field(
        None, description="position, heading, or a list (default: the entry's priorities)")
    objective: Annotated[str, Metric()] = Field(description="the metric minimised")
    aggregate: _AGGREGATE = Field("max", description="over the scenarios")
    q: _Q = Field(None, description="with aggregate = \"quantile\"")
    constraints: Annotated[tuple[str, ...], StrList()] = Field(
        (), description='each must hold in every scenario: "first == priority", or "<metric> '
                        '<op> <number>" with op one of <= < >= > ==')
    variables: dict[str, Annotated[tuple[float, float] | VariableTable, Tagged(
        "bounds", {"bounds": VariableTable}, Bounds())]] | None = Field(
        None, description="name -> [lo, hi] or a table: kr, kphi, or a keyword option of the "
                          "controller")
    optimizer: OptimizerSpec = Field(OptimizerSpec.model_validate({}), description="the search")
    pareto: ParetoTable | None = Field(None, description="a second objective")
    sensitivity: SensitivitySpec = Field(SensitivitySpec.model_validate({}),
                                          description="curves through the best design")


def parse_design(study: Study, table: Mapping[str, Any] | None = None) -> DesignSpec:
    """Check the ``[design]`` section of ``study`` (or ``table`` in its place).

    Raises
    ------
    StudyError
        No ``[design]`` section, an unknown key, an unknown controller label,
        metric or method, bad bounds, a variable the controller does not have;
        the message names the file, the field and the fix.
    """
    src = str(study.source)
    raw = study.design if table is None else table
    if raw is None:
        raise StudyError(f"{src}: field 'design': is missing (add a [design] table naming "
                         "the controller, the objective and [design.variables]; see "
                         "qpguide.design.schema)")
    d: DesignSection = validate_file(DesignSection, raw, src, StudyError, "design")

    def fail(path: str, text: str, fix: str = "") -> Exception:
        return field_error(StudyError, src, f"design.{path}", text, fix)

    controllers = _controllers(d, study, fail)
    priorities = _priorities(d, controllers, fail)
    objective = _objective(d, "", fail)
    constraints = _constraints(d, priorities, fail)
    variables = _variables(d, controllers, fail)
    _check_optimizer(d.optimizer, variables, fail)
    second = None
    if d.pareto is not None:
        _only(d.pareto, ("points", "maxiter"), d.pareto.method == "archive",
              "applies to method = \"epsilon\" only", "remove it, or set method = \"epsilon\"",
              "pareto.", fail)
        second = _objective(d.pareto, "pareto.", fail)
    if d.sensitivity.points in (1, 2):
        raise fail("sensitivity.points", f"{d.sensitivity.points} points show no curve",
                   "give 0 (none) or 3..101")
    problems = []
    for ctrl in controllers:
        own = tuple(v for v in variables if v.controllers is None or ctrl.label in v.controllers)
        if not own:
            raise fail("variables", f"no variable applies to controller '{ctrl.label}'",
                       "add a variable without 'controllers', or list the label in one")
        for prio in priorities[ctrl.label]:
            problems.append(Problem(ctrl, prio, own))
    for key, o in (("objective", objective), ("pareto.objective", second)):
        if o and o.metric in DERIVED_METRICS and any(p.priority == "none" for p in problems):
            raise fail(key, f"{o.metric!r} needs a task-priority law (a controller of the "
                       "design ignores the priority)", "name the task's own metric, e.g. "
                       "settle_position")
    optimizer = d.optimizer
    if optimizer.method == "grid":
        total = max(math.prod(grid_points(v, optimizer.points) for v in p.variables)
                    for p in problems)
        if total > MAX_GRID:
            raise fail("optimizer.points", f"the grid has {total} candidates, more than "
                       f"{MAX_GRID}", "use fewer points or differential_evolution")
    return DesignSpec(tuple(problems), objective, constraints, optimizer, d.pareto, second,
                      d.sensitivity, src)


def grid_points(v: Variable, points: Mapping[str, int] | int) -> int:
    """Grid points of ``v`` (an integer variable has at most its whole values)."""
    n = points if isinstance(points, int) else points[v.name]
    if v.integer:
        n = min(n, int(math.floor(v.hi) - math.ceil(v.lo)) + 1)
    return n


def _controllers(d: DesignSection, study: Study, fail: Any) -> list[ControllerSpec]:
    by_label = {c.label: c for c in study.controllers}
    out = []
    for i, label in enumerate(d.controller):
        key = "controller" if len(d.controller) == 1 else f"controller[{i}]"
        if label not in by_label:
            raise fail(key, f"no [[controller]] labelled {label!r}",
                       f"use one of {', '.join(sorted(by_label))}, or add a [[controller]] "
                       f"entry with name = \"{label}\"")
        out.append(by_label[label])
    if len({c.label for c in out}) != len(out):
        raise fail("controller", "names a label twice", "name every label once")
    return out


def _priorities(d: DesignSection, controllers: list[ControllerSpec], fail: Any
                ) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    given = tuple(dict.fromkeys(d.priority)) if d.priority is not None else None
    for c in controllers:
        if c.priorities == ("none",):
            if given is not None and given != ("none",):
                raise fail("priority", f"controller '{c.label}' ({c.name}) ignores the "
                           "priority", "leave 'priority' out for it")
            out[c.label] = ("none",)
            continue
        prios = given if given is not None else c.priorities
        for p in prios:
            if p not in ("position", "heading"):
                raise fail("priority", f"unknown priority {p!r}",
                           "use 'position', 'heading' or both")
        out[c.label] = prios
    return out


def _objective(t: DesignSection | ParetoTable, prefix: str, fail: Any) -> Objective:
    if t.aggregate == "quantile":
        if t.q is None:
            raise fail(f"{prefix}q", "is missing", "give the quantile as a fraction, e.g. 0.9")
        return Objective(t.objective, t.aggregate, t.q)
    if t.q is not None:
        raise fail(f"{prefix}q", f"applies to aggregate = \"quantile\" only, not "
                   f"{t.aggregate!r}", "remove it, or set aggregate = \"quantile\"")
    return Objective(t.objective, t.aggregate, 1.0)


def _constraints(d: DesignSection, priorities: Mapping[str, tuple[str, ...]], fail: Any
                 ) -> tuple[Constraint, ...]:
    out = []
    for i, text in enumerate(d.constraints):
        key = f"constraints[{i}]"
        m = _CONSTRAINT.match(text)
        if m is None:
            raise fail(key, f"cannot read {text!r}",
                       "write \"first == priority\" or \"<metric> <op> <number>\" with op "
                       f"one of {' '.join(_OPS)}, e.g. \"max_bound_ratio <= 1.0\"")
        name, op, rhs = m.groups()
        if name in _ORDER_NAMES:
            if op != "==" or rhs != "priority":
                raise fail(key, f"{text!r}: the order constraint is \"{name} == priority\"",
                           "write it so, or constrain a numeric metric")
            if any(p == ("none",) for p in priorities.values()):
                raise fail(key, "a controller of the design ignores the priority",
                           "remove the order constraint, or tune a task-priority law")
            out.append(Constraint(text, "first", "=="))
            continue
        try:
            metric = Metric().check(name)
        except FieldValueError as exc:
            raise fail(key, exc.text) from None
        try:
            bound = float(rhs)
        except ValueError:
            raise fail(key, f"{text!r}: {rhs!r} is not a number",
                       "compare a metric with a number, e.g. \"traction_peak <= 1\"") from None
        if not math.isfinite(bound):
            raise fail(key, f"{text!r}: the bound must be finite", "give a finite number")
        out.append(Constraint(text, metric, op, bound))
    return tuple(out)


def _variables(d: DesignSection, controllers: list[ControllerSpec], fail: Any
               ) -> tuple[Variable, ...]:
    if d.variables is None:
        raise fail("variables", "is missing", "add [design.variables], e.g. kr = [0.5, 8.0]")
    if not d.variables:
        raise fail("variables", "has no variable", "add one, e.g. kr = [0.5, 8.0]")
    labels = {c.label for c in controllers}
    out = []
    for name, v in d.variables.items():
        if isinstance(v, VariableTable):
            (lo, hi), scale, integer, only = v.bounds, v.scale, v.integer, v.controllers
            where = f"variables.{name}.bounds"
        else:
            (lo, hi), scale, integer, only = v, "linear", False, None
            where = f"variables.{name}"
        for label in only or ():
            if label not in labels:
                raise fail(f"variables.{name}.controllers", f"{label!r} is not a controller "
                           "of the design",
                           f"use labels of design.controller: {', '.join(sorted(labels))}")
        if scale == "log" and lo <= 0:
            raise fail(where, f"a log scale needs lo > 0, got {lo:g}",
                       "give positive bounds or scale = \"linear\"")
        if integer and math.floor(hi) < math.ceil(lo):
            raise fail(where, f"[{lo:g}, {hi:g}] holds no whole number",
                       "widen the bounds or drop integer = true")
        var = Variable(name, lo, hi, scale, integer, only)
        _check_variable(where, var, controllers, fail)
        out.append(var)
    return tuple(out)


def _check_variable(where: str, var: Variable, controllers: list[ControllerSpec],
                    fail: Any) -> None:
    """Bounds within the study's ranges; controller options that the controller has."""
    if var.name in GAINS:
        lo, hi, unit, _ = RANGES[var.name]
        if var.lo < lo or var.hi > hi:
            raise fail(where, f"[{var.lo:g}, {var.hi:g}] leaves {lo:g}..{hi:g} {unit}",
                       f"give {var.name} bounds within {lo:g}..{hi:g} {unit}")
        return
    for ctrl in controllers:
        if var.controllers is not None and ctrl.label not in var.controllers:
            continue
        params = inspect.signature(controller_class(ctrl.name).__init__).parameters
        if var.name not in params or var.name in ("self", "robot", "priority"):
            opts = sorted(p for p in params if p not in ("self", "robot", "priority"))
            raise fail(f"variables.{var.name}", f"controller '{ctrl.label}' ({ctrl.name}) has "
                       f"no option {var.name!r}", f"use one of {', '.join(opts)}, or restrict "
                       "the variable with controllers = [...]")
        if var.name == "c1" and not (var.lo > 0.0 and var.hi <= 1.0):
            raise fail(where, f"c1 is the first task's share of the capacity, in (0, 1]; got "
                       f"[{var.lo:g}, {var.hi:g}]", "give bounds within (0, 1]")
        if var.name == "horizon" and not (var.integer and var.lo >= 1):
            raise fail(where, "the MPC horizon is a whole number of steps >= 1",
                       "give bounds >= 1 and integer = true")


def _only(t: Table, keys: Sequence[str], applies: bool, text: str, fix: str, prefix: str,
          fail: Any) -> None:
    """Refuse the keys of ``t`` that were written but do not apply."""
    for k in keys:
        if applies and k in t.model_fields_set:
            raise fail(f"{prefix}{k}", text, fix)


def _check_optimizer(o: OptimizerSpec, variables: tuple[Variable, ...], fail: Any) -> None:
    _only(o, ("points",), o.method != "grid", "applies to method = \"grid\" only",
          "remove it, or set method = \"grid\"", "optimizer.", fail)
    _only(o, ("maxiter", "popsize", "tol", "init"), o.method == "grid",
          "applies to method = \"differential_evolution\" only",
          "remove it, or use differential_evolution", "optimizer.", fail)
    points = o.points
    if isinstance(points, dict):
        names = [v.name for v in variables]
        for k in points:
            if k not in names:
                raise fail(f"optimizer.points.{k}", "unknown key",
                           f"keys allowed here: {', '.join(names)}")
        for n in names:
            if n not in points:
                raise fail(f"optimizer.points.{n}", "is missing", "add it")
