"""The ``[design]`` section of a study file: what to tune, against what, under which limits.

:func:`qpguide.studies.schema.load_study` keeps the table as written
(``Study.design``); :func:`parse_design` checks every key here, and every
error names the file, the field and the fix. The scenario set of a design is
the study itself: its robots, references, initial conditions (named and
random) and plants; a candidate design is evaluated on every one of them.

Schema::

    [design]
    controller = "sigma"            # label of a [[controller]] entry, or a list of labels:
                                    # each label (x each priority) is tuned on its own
    priority = "position"           # "position" | "heading", or a list (default: the
                                    # controller entry's priorities)
    objective = "settle_position"   # a per-run metric (METRIC_FIELDS) or a derived one:
                                    # settle_high, settle_low, iae_high, iae_low (the task
                                    # of high / low priority of the run)
    aggregate = "max"               # over the scenarios: max | mean | quantile
    q = 0.9                         # with aggregate = "quantile", in [0, 1]
    constraints = ["first == priority", "max_bound_ratio <= 1.0"]
                                    # each must hold in every scenario: "first == priority"
                                    # (also "order == priority"), or "<metric> <op> <number>"
                                    # with op one of <= < >= > ==

    [design.variables]              # one or more; bounds [lo, hi] with lo < hi
    kr = [0.5, 8.0]                 # the study's gains Kr, Kphi [1/s]
    kphi = { bounds = [0.5, 8.0], scale = "log" }   # scale: "linear" (default) | "log"
    c1 = { bounds = [0.2, 1.0], controllers = ["sigma"] }
                                    # any other name is a keyword option of the controller
                                    # (sigma: c1; mpc: horizon, step, priority_weight, ...);
                                    # controllers: the labels it applies to (default: all)
    horizon = { bounds = [5, 40], integer = true }  # integer: whole values only

    [design.optimizer]
    method = "differential_evolution"   # default; or "grid"
    seed = 1                        # integer >= 0 (default 0)
    maxiter = 30                    # DE generations after the initial population (1..10000)
    popsize = 15                    # DE: members per variable (scipy's popsize, 1..1000)
    tol = 0.01                      # DE: relative convergence tolerance (0..1)
    init = "latinhypercube"         # DE: latinhypercube | sobol | halton | random
    points = 9                      # grid: points per variable (2..1000), or a table
                                    # { kr = 17, kphi = 5 }; at most MAX_GRID candidates

    [design.pareto]                 # optional: a second objective (speed against effort)
    objective = "command_tv"        # a metric, as objective
    aggregate = "max"               # as above (q = ... with quantile)
    method = "archive"              # archive: the non-dominated designs among all
                                    # evaluated; epsilon: also minimise the objective
                                    # under `points` levels of the second one
    points = 5                      # epsilon levels (2..50)
    maxiter = 5                     # DE generations per level (epsilon)

    [design.sensitivity]            # optional; the objective along each variable
    points = 7                      # through the optimum, the others held (0: none; 3..101)
    span = 0.25                     # half-width as a fraction of the variable's range
                                    # (in its scale; 0..1)

Unsettled runs. A settling time that is ``nan`` (the error never stays
within its tolerance) counts as the run's duration: a censored value, worse
than every settled run, so that the optimiser still sees a direction.

The constraint ``first == priority``. It reads the order a run tests
(:func:`qpguide.metrics.decided_order` with the study's ``order_margin``).
A run passes when both tasks settle and the low-priority task does not
settle before the high-priority one: in a decided run that is ``order ==
priority`` (a tie passes). A ``trivial`` run (an error started close to its
tolerance) passes on the same rule, and also when its low-priority error
never left its tolerance (settling time 0, e.g. the undisturbed heading of
the ``position_only`` start): it fails only when the low-priority task was
out of tolerance and settled first.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from qpguide.errors import StudyError
from qpguide.guidance.registry import controller_class
from qpguide.results.table import METRIC_FIELDS, STRING_COLUMNS
from qpguide.schema import Fields
from qpguide.studies.schema import RANGES, ControllerSpec, Study

__all__ = ["DesignSpec", "Problem", "Variable", "Constraint", "Objective", "OptimizerSpec",
           "ParetoSpec", "SensitivitySpec", "parse_design", "DERIVED_METRICS",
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
    """A decision variable.

    Attributes
    ----------
    name : str
        ``kr``, ``kphi`` or a keyword option of the controller.
    lo, hi : float
        Bounds, ``lo < hi``.
    scale : {"linear", "log"}
        The optimiser searches ``log10`` of the value with ``"log"``.
    integer : bool
        Whole values only.
    controllers : tuple of str or None
        Labels of the controllers it applies to (``None``: all).
    """

    name: str
    lo: float
    hi: float
    scale: str = "linear"
    integer: bool = False
    controllers: tuple[str, ...] | None = None

    @property
    def is_gain(self) -> bool:
        return self.name in GAINS

    def to_unit(self, value: float) -> float:
        """The value in the optimiser's coordinate (``log10`` for a log scale)."""
        return math.log10(value) if self.scale == "log" else float(value)

    def from_unit(self, u: float) -> float:
        """The value of the optimiser's coordinate ``u``, rounded (:meth:`round`)."""
        return self.round(10.0 ** u if self.scale == "log" else u)

    @property
    def unit_bounds(self) -> tuple[float, float]:
        return self.to_unit(self.lo), self.to_unit(self.hi)

    def round(self, value: float) -> float:
        """``value`` within the bounds, to 6 significant digits (whole for an integer).

        The rounded value is the one simulated and the one that names the
        candidate, so a resumed design finds its evaluations.
        """
        v = min(max(float(value), self.lo), self.hi)
        if self.integer:
            return float(round(v))
        return float(f"{v:.6g}")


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
    """A constraint that must hold in every scenario.

    ``metric == "first"`` is the order constraint (``first == priority``);
    otherwise ``metric op bound``.
    """

    text: str
    metric: str
    op: str
    bound: float = math.nan

    @property
    def is_order(self) -> bool:
        return self.metric == "first"


@dataclass(frozen=True)
class OptimizerSpec:
    method: str = "differential_evolution"
    seed: int = 0
    maxiter: int = 30
    popsize: int = 15
    tol: float = 0.01
    init: str = "latinhypercube"
    points: Mapping[str, int] | int = 9


@dataclass(frozen=True)
class ParetoSpec:
    objective: Objective
    method: str = "archive"
    points: int = 5
    maxiter: int = 5


@dataclass(frozen=True)
class SensitivitySpec:
    points: int = 7
    span: float = 0.25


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
    """A validated ``[design]`` section.

    Attributes
    ----------
    problems : tuple of Problem
        One per controller label and priority.
    objective : Objective
    constraints : tuple of Constraint
    optimizer : OptimizerSpec
    pareto : ParetoSpec or None
    sensitivity : SensitivitySpec
    source : str
        The study file (for messages).
    """

    problems: tuple[Problem, ...]
    objective: Objective
    constraints: tuple[Constraint, ...]
    optimizer: OptimizerSpec
    pareto: ParetoSpec | None
    sensitivity: SensitivitySpec
    source: str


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
    f = Fields(raw, src, "design", StudyError)
    controllers = _controllers(f, study)
    priorities = _priorities(f, controllers)
    objective = _objective(f, "objective")
    constraints = _constraints(f, priorities)
    variables = _variables(f, controllers)
    optimizer = _optimizer(f, variables)
    pareto = _pareto(f.sub("pareto")) if f.has("pareto") else None
    sensitivity = _sensitivity(f.sub("sensitivity")) if f.has("sensitivity") \
        else SensitivitySpec()
    f.finish()
    problems = []
    for ctrl in controllers:
        own = tuple(v for v in variables if v.controllers is None or ctrl.label in v.controllers)
        if not own:
            raise f.fail("variables", f"no variable applies to controller '{ctrl.label}'",
                         "add a variable without 'controllers', or list the label in one")
        for prio in priorities[ctrl.label]:
            problems.append(Problem(ctrl, prio, own))
    derived = [(k, o.metric) for k, o in (("objective", objective),
                                          ("pareto.objective", pareto and pareto.objective))
               if o and o.metric in DERIVED_METRICS]
    for key, metric in derived:
        if any(p.priority == "none" for p in problems):
            raise f.fail(key, f"{metric!r} needs a task-priority law (a controller of the "
                         "design ignores the priority)", "name the task's own metric, e.g. "
                         "settle_position")
    if optimizer.method == "grid":
        total = max(_grid_size(p.variables, optimizer.points) for p in problems)
        if total > MAX_GRID:
            raise f.fail("optimizer.points", f"the grid has {total} candidates, more than "
                         f"{MAX_GRID}", "use fewer points or differential_evolution")
    return DesignSpec(tuple(problems), objective, constraints, optimizer, pareto, sensitivity,
                      src)


def _grid_size(variables: Sequence[Variable], points: Mapping[str, int] | int) -> int:
    n = 1
    for v in variables:
        n *= grid_points(v, points)
    return n


def grid_points(v: Variable, points: Mapping[str, int] | int) -> int:
    """Grid points of ``v`` (an integer variable has at most its whole values)."""
    n = points if isinstance(points, int) else points[v.name]
    if v.integer:
        n = min(n, int(math.floor(v.hi) - math.ceil(v.lo)) + 1)
    return n


def _controllers(f: Fields, study: Study) -> list[ControllerSpec]:
    labels = f.string_list("controller")
    by_label = {c.label: c for c in study.controllers}
    if not labels:
        raise f.fail("controller", "is empty", "name a [[controller]] label")
    out = []
    for i, label in enumerate(labels):
        key = "controller" if len(labels) == 1 else f"controller[{i}]"
        if label not in by_label:
            raise f.fail(key, f"no [[controller]] labelled {label!r}",
                         f"use one of {', '.join(sorted(by_label))}, or add a [[controller]] "
                         f"entry with name = \"{label}\"")
        out.append(by_label[label])
    if len({c.label for c in out}) != len(out):
        raise f.fail("controller", "names a label twice", "name every label once")
    return out


def _priorities(f: Fields, controllers: list[ControllerSpec]) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    given = tuple(dict.fromkeys(f.string_list("priority"))) if f.has("priority") else None
    for c in controllers:
        if c.priorities == ("none",):
            if given is not None and given != ("none",):
                raise f.fail("priority", f"controller '{c.label}' ({c.name}) ignores the "
                             "priority", "leave 'priority' out for it")
            out[c.label] = ("none",)
            continue
        prios = given if given is not None else c.priorities
        for p in prios:
            if p not in ("position", "heading"):
                raise f.fail("priority", f"unknown priority {p!r}",
                             "use 'position', 'heading' or both")
        out[c.label] = prios
    return out


def _metric(f: Fields, key: str, name: str) -> str:
    if name in NUMERIC_METRICS or name in DERIVED_METRICS:
        return name
    import difflib

    known = [*NUMERIC_METRICS, *DERIVED_METRICS]
    near = difflib.get_close_matches(name, known, n=1)
    hint = f"did you mean '{near[0]}'? " if near else ""
    raise f.fail(key, f"unknown metric {name!r}",
                 f"{hint}use a per-run metric: {', '.join(known)}")


def _objective(f: Fields, key: str) -> Objective:
    metric = _metric(f, key, f.string(key))
    aggregate = f.string("aggregate", "max", choices=AGGREGATES)
    if aggregate == "quantile":
        q = f.number("q", within=(0.0, 1.0), fix="give the quantile as a fraction, e.g. 0.9")
    else:
        if f.has("q"):
            raise f.fail("q", f"applies to aggregate = \"quantile\" only, not {aggregate!r}",
                         "remove it, or set aggregate = \"quantile\"")
        q = 1.0
    return Objective(metric, aggregate, q)


def _constraints(f: Fields, priorities: Mapping[str, tuple[str, ...]]) -> tuple[Constraint, ...]:
    texts = f.string_list("constraints", [])
    out = []
    for i, text in enumerate(texts):
        key = f"constraints[{i}]"
        m = _CONSTRAINT.match(text)
        if m is None:
            raise f.fail(key, f"cannot read {text!r}",
                         "write \"first == priority\" or \"<metric> <op> <number>\" with op "
                         f"one of {' '.join(_OPS)}, e.g. \"max_bound_ratio <= 1.0\"")
        name, op, rhs = m.groups()
        if name in _ORDER_NAMES:
            if op != "==" or rhs != "priority":
                raise f.fail(key, f"{text!r}: the order constraint is \"{name} == priority\"",
                             "write it so, or constrain a numeric metric")
            if any(p == ("none",) for p in priorities.values()):
                raise f.fail(key, "a controller of the design ignores the priority",
                             "remove the order constraint, or tune a task-priority law")
            out.append(Constraint(text, "first", "=="))
            continue
        metric = _metric(f, key, name)
        try:
            bound = float(rhs)
        except ValueError:
            raise f.fail(key, f"{text!r}: {rhs!r} is not a number",
                         "compare a metric with a number, e.g. \"traction_peak <= 1\"") from None
        if not math.isfinite(bound):
            raise f.fail(key, f"{text!r}: the bound must be finite", "give a finite number")
        out.append(Constraint(text, metric, op, bound))
    return tuple(out)


def _bounds_of(v: Fields, key: str, name: str) -> tuple[float, float]:
    raw = v.raw(key)
    if not isinstance(raw, list) or len(raw) != 2:
        raise v.fail(key, f"must be [lo, hi], got {raw!r}", f"e.g. {name} = [0.5, 8.0]")
    lo, hi = (v.check_number(f"{key}[{i}]", x) for i, x in enumerate(raw))
    if not lo < hi:
        raise v.fail(key, f"must have lo < hi, got [{lo:g}, {hi:g}]",
                     "give the lower bound first, and a range of positive width")
    return lo, hi


def _variables(f: Fields, controllers: list[ControllerSpec]) -> tuple[Variable, ...]:
    if not f.has("variables"):
        raise f.fail("variables", "is missing", "add [design.variables], e.g. kr = [0.5, 8.0]")
    table = f.sub("variables")
    names = [str(k) for k in table.table]
    if not names:
        raise f.fail("variables", "has no variable", "add one, e.g. kr = [0.5, 8.0]")
    labels = {c.label for c in controllers}
    out = []
    for name in names:
        raw = table.raw(name)
        if isinstance(raw, Mapping):
            v = table.sub(name)
            lo, hi = _bounds_of(v, "bounds", name)
            scale = v.string("scale", "linear", choices=SCALES)
            integer = v.boolean("integer", False)
            only = tuple(v.string_list("controllers")) if v.has("controllers") else None
            v.finish()
            where = f"variables.{name}.bounds"
        else:
            lo, hi = _bounds_of(table, name, name)
            scale, integer, only = "linear", False, None
            where = f"variables.{name}"
        if only is not None:
            for label in only:
                if label not in labels:
                    raise f.fail(f"variables.{name}.controllers", f"{label!r} is not a "
                                 "controller of the design",
                                 f"use labels of design.controller: {', '.join(sorted(labels))}")
        if scale == "log" and lo <= 0:
            raise f.fail(where, f"a log scale needs lo > 0, got {lo:g}",
                         "give positive bounds or scale = \"linear\"")
        if integer and math.floor(hi) < math.ceil(lo):
            raise f.fail(where, f"[{lo:g}, {hi:g}] holds no whole number",
                         "widen the bounds or drop integer = true")
        var = Variable(name, lo, hi, scale, integer, only)
        _check_variable(f, where, var, controllers)
        out.append(var)
    table.finish()
    return tuple(out)


def _check_variable(f: Fields, where: str, var: Variable,
                    controllers: list[ControllerSpec]) -> None:
    """Bounds within the study's ranges; controller options that the controller has."""
    if var.is_gain:
        lo, hi, unit, _ = RANGES[var.name]
        if var.lo < lo or var.hi > hi:
            raise f.fail(where, f"[{var.lo:g}, {var.hi:g}] leaves {lo:g}..{hi:g} {unit}",
                         f"give {var.name} bounds within {lo:g}..{hi:g} {unit}")
        return
    import inspect

    for ctrl in controllers:
        if var.controllers is not None and ctrl.label not in var.controllers:
            continue
        params = inspect.signature(controller_class(ctrl.name).__init__).parameters
        if var.name not in params or var.name in ("self", "robot", "priority"):
            opts = sorted(p for p in params if p not in ("self", "robot", "priority"))
            raise f.fail(f"variables.{var.name}", f"controller '{ctrl.label}' "
                         f"({ctrl.name}) has no option {var.name!r}",
                         f"use one of {', '.join(opts)}, or restrict the variable with "
                         "controllers = [...]")
        if var.name == "c1" and not (var.lo > 0.0 and var.hi <= 1.0):
            raise f.fail(where, f"c1 is the first task's share of the capacity, in (0, 1]; "
                         f"got [{var.lo:g}, {var.hi:g}]", "give bounds within (0, 1]")
        if var.name == "horizon" and not (var.integer and var.lo >= 1):
            raise f.fail(where, "the MPC horizon is a whole number of steps >= 1",
                         "give bounds >= 1 and integer = true")


def _optimizer(f: Fields, variables: tuple[Variable, ...]) -> OptimizerSpec:
    if not f.has("optimizer"):
        return OptimizerSpec()
    o = f.sub("optimizer")
    method = o.string("method", "differential_evolution", choices=METHODS)
    seed = o.integer("seed", 0, minimum=0, maximum=2**32 - 1,
                     fix="give a seed between 0 and 2^32 - 1")
    maxiter = o.integer("maxiter", 30, minimum=1, maximum=10_000,
                        fix="give 1..10000 generations")
    popsize = o.integer("popsize", 15, minimum=1, maximum=1000,
                        fix="give 1..1000 members per variable")
    tol = o.number("tol", 0.01, within=(0.0, 1.0), fix="give a fraction, e.g. 0.01")
    init = o.string("init", "latinhypercube", choices=DE_INITS)
    points: Mapping[str, int] | int = 9
    if o.has("points"):
        raw = o.raw("points")
        if isinstance(raw, Mapping):
            p = o.sub("points")
            points = {v.name: p.integer(v.name, minimum=2, maximum=1000,
                                        fix="give 2..1000 points") for v in variables}
            p.finish()
        else:
            points = o.integer("points", minimum=2, maximum=1000, fix="give 2..1000 points")
    if method != "grid" and o.has("points"):
        raise o.fail("points", "applies to method = \"grid\" only",
                     "remove it, or set method = \"grid\"")
    if method == "grid":
        for name in ("maxiter", "popsize", "tol", "init"):
            if o.has(name):
                raise o.fail(name, "applies to method = \"differential_evolution\" only",
                             "remove it, or use differential_evolution")
    o.finish()
    return OptimizerSpec(method, seed, maxiter, popsize, tol, init, points)


def _pareto(p: Fields) -> ParetoSpec:
    objective = _objective(p, "objective")
    method = p.string("method", "archive", choices=PARETO_METHODS)
    points = p.integer("points", 5, minimum=2, maximum=50, fix="give 2..50 levels")
    maxiter = p.integer("maxiter", 5, minimum=1, maximum=10_000, fix="give 1..10000")
    if method == "archive":
        for name in ("points", "maxiter"):
            if p.has(name):
                raise p.fail(name, "applies to method = \"epsilon\" only",
                             "remove it, or set method = \"epsilon\"")
    p.finish()
    return ParetoSpec(objective, method, points, maxiter)


def _sensitivity(s: Fields) -> SensitivitySpec:
    points = s.integer("points", 7, minimum=0, maximum=101, fix="give 0 (none) or 3..101")
    if points in (1, 2):
        raise s.fail("points", f"{points} points show no curve", "give 0 (none) or 3..101")
    span = s.number("span", 0.25, within=(0.0, 1.0), fix="give a fraction of the range")
    if span <= 0:
        raise s.fail("span", "must be > 0", "give a fraction of the range, e.g. 0.25")
    s.finish()
    return SensitivitySpec(points, span)
