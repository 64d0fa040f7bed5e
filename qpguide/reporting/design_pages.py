"""The report of a design folder (``qpguide tune``): a summary, per problem the search,
sensitivity, Pareto front and scenario metrics, then the design as run. The same folder
gives the same bytes (the PDF dates are those of the evaluations)."""

from __future__ import annotations

import datetime
import io
import json
import math
import textwrap
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib
from matplotlib.axes import Axes
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from matplotlib.transforms import Bbox

from qpguide.metrics import ORDER_MARGIN
from qpguide.reporting.layout import page
from qpguide.reporting.style import RC
from qpguide.reporting.table_pages import draw_table
from qpguide.reporting.tables import Table
from qpguide.results.design import DesignFolder as DesignFiles
from qpguide.results.design import is_design_folder
from qpguide.results.table import with_order
from qpguide.util.atomic import atomic_write

__all__ = ["DesignFolder", "is_design_folder", "design_tables", "scenario_table", "short_names",
           "design_pages", "write_design_pdf"]

Doc = dict[str, Any]

_UNITS = {"iae_position": "m s", "iae_heading": "rad s", "iae_high": "",
          "iae_low": "", "peak_e_r": "m", "peak_e_phi": "rad", "peak_wheel_accel": "rad/s^2"}


def _unit(metric: str) -> str:
    if metric.startswith("settle"):
        return "s"
    return _UNITS.get(metric, "")


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    return f"{float(v):.{digits}g}"


def _values(values: Mapping[str, float]) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in values.items())


class DesignFolder(DesignFiles):
    """A design folder, read now: a :class:`StudyError` naming the file if it is not one,
    does not parse or is of another format."""

    def __init__(self, root: str | Path) -> None:
        super().__init__(root)
        self.doc  # noqa: B018 - read now: a folder that is not one fails here

    @property
    def name(self) -> str:
        return str(self.doc["study"]["name"])

    @property
    def problems(self) -> list[Doc]:
        return list(self.doc["problems"])

    def of(self, problem: str) -> list[Doc]:
        """The evaluations of a problem, in order."""
        return [e for e in self.evaluations if e["problem"] == problem]

    def by_candidate(self, problem: str) -> dict[str, Doc]:
        return {e["candidate"]: e for e in self.of(problem)}


# --- tables ---------------------------------------------------------------------------

def design_tables(d: DesignFolder) -> list[Table]:
    """The summary table of every problem (baseline and tuned objective, best values)."""
    doc = d.doc
    obj = doc["objective"]
    second = doc.get("pareto")
    header = ["problem", "variables (bounds)", "study's values", "objective", "tuned values",
              "objective", "change", "found by", "evaluations"]
    if second:
        header.insert(6, "second objective")
    rows = []
    for p in d.problems:
        base = p.get("baseline")
        best = p.get("best_evaluation")
        bounds = ", ".join(f"{v['name']} {_fmt(v['lo'])}..{_fmt(v['hi'])}"
                           + (" log" if v["scale"] == "log" else "") for v in p["variables"])
        b_obj = base["objective"] if base else math.nan
        b_txt = "-" if not base else (_fmt(b_obj) + ("" if base["feasible"] else
                                                     " (infeasible)"))
        t_obj = p["objective"] if p["best"] is not None else math.nan
        change = "-"
        if base and p["best"] is not None and math.isfinite(b_obj) and b_obj != 0:
            change = f"{100 * (t_obj - b_obj) / abs(b_obj):+.1f} %"
        row = [p["key"], bounds, _values(base["values"]) if base else "-", b_txt,
               _values(p["best"]) if p["best"] else "none feasible", _fmt(t_obj), change,
               found_by(p), str(p["evaluations"])]
        if second:
            row.insert(6, _fmt(best["second"]) if best else "-")
        rows.append(row)
    cons = "; ".join(doc["constraints"]) or "none"
    second_text = f" Second objective (of the tuned design): {second['text']}." if second \
        else ""
    note = (f"Objective: {obj['text']} over the scenarios [{_unit(obj['metric'])}]."
            f"{second_text} Constraints in every scenario: {cons}. Study's values: its own "
            "gains and options (outside the bounds they are shown, not searched). A settling "
            "time that never settles counts as the run's duration. change: tuned against "
            "the study's values. Tuned values: the best feasible design of every evaluation "
            "(search, Pareto levels, sensitivity sweeps); found by: the phase that evaluated "
            "it (a sweep point that beats the search's best is the best, and the sweeps are "
            "then made again through it)."
            + "".join(f" {p['key']}: {_off_center(p)}." for p in d.problems
                      if _off_center(p)))
    return [Table(f"Design '{d.name}': tuned against the study's values", header, rows,
                  note, align_left=3)]


def found_by(problem: Doc) -> str:
    """The phase that evaluated the best design of ``problem`` (``"search"``,
    ``"sweeps (2 rounds)"``, ...), ``"-"`` without one."""
    best = problem.get("best_evaluation")
    if not best:
        return "-"
    role = str(best.get("role", "?"))
    if role == "baseline":
        return "study's values"
    if role == "sensitivity":
        # a folder written before the sweeps were re-centred records no rounds
        return f"sweeps ({_rounds(problem)})" if problem.get("sensitivity_rounds") else "sweeps"
    return role


def _rounds(problem: Doc) -> str:
    n = int(problem.get("sensitivity_rounds") or 0)
    return f"{n} round{'s' if n != 1 else ''}"


def _off_center(problem: Doc) -> str:
    """What to say when the sweeps are not centred on the best design, else ``""``."""
    center = problem.get("sensitivity_center")
    best = problem.get("best_evaluation")
    if not center or not best or best.get("candidate") == center:
        return ""
    return (f"the last round of sweeps allowed ({_rounds(problem)}) found a better design "
            "than its centre: the best shown is that one, the sweeps go through the centre")


SCENARIO_COLUMNS = ("settle_position", "settle_heading", "order", "iae_position",
                    "iae_heading", "max_bound_ratio", "saturated_fraction")


def scenario_table(d: DesignFolder, problem: Doc, which: str = "best_evaluation") -> Table:
    """Metrics of the best (or ``"baseline"``) design of ``problem`` on every scenario."""
    ev = problem.get(which)
    extra = []
    pareto = d.doc.get("pareto")
    if pareto and pareto["metric"] not in SCENARIO_COLUMNS:
        extra.append(pareto["metric"])
    metric = d.doc["objective"]["metric"]
    cols = [*SCENARIO_COLUMNS, *(m for m in (metric,) if m not in SCENARIO_COLUMNS
                                 and not m.endswith(("_high", "_low"))), *extra]
    header = ["scenario", *cols]
    rows = []
    scenarios = list(ev.get("scenarios", [])) if ev else []
    names = short_names([str(r["scenario"]) for r in scenarios])
    for name, r in zip(names, scenarios, strict=True):
        order = _order(r, d.doc["study"])
        rows.append([name, *(order if c == "order" else _fmt(r.get(c)) for c in cols)])
    kind = "best" if which == "best_evaluation" else "baseline"
    values = _values(ev["values"]) if ev else "-"
    return Table(f"{problem['key']}: the {kind} design ({values}) on every scenario",
                 header, rows, "scenario: the parts of the run id that differ between the "
                 "scenarios (robot.reference.initial.plant). order: the task that settled "
                 "first, 'trivial' when an error started within order_margin tolerances "
                 "(qpguide.metrics.decided_order).", align_left=1)


def short_names(run_ids: Sequence[str]) -> list[str]:
    """The parts of the run ids (``robot.reference.initial.plant.label.priority``) that
    differ between them; the initial condition when they all agree."""
    parts = [r.split(".") for r in run_ids]
    if not parts or len({len(p) for p in parts}) != 1:
        return list(run_ids)
    keep = [i for i in range(len(parts[0])) if len({p[i] for p in parts}) > 1]
    if not keep:
        keep = [2] if len(parts[0]) > 2 else list(range(len(parts[0])))
    return [".".join(p[i] for i in keep) for p in parts]


def _order(row: Mapping[str, Any], study: Mapping[str, Any]) -> str:
    (done,) = with_order([dict(row)], float(study["position_tol"]), float(study["heading_tol"]),
                         float(study.get("order_margin", ORDER_MARGIN)))
    return str(done["order"]) or "failed"


# --- pages ----------------------------------------------------------------------------

def _footer(fig: Figure, d: DesignFolder, label: str) -> None:
    fig.text(0.98, 0.012, f"qpguide design report: {d.name} / {label}", ha="right",
             fontsize=6.5, color="#666666")


def _draw_table(fig: Figure, table: Table, y: float, max_rows: int = 24) -> float:
    chunk = table.rows[:max_rows] or [["-"] * len(table.header)]
    # a header is bold and wraps at 16 characters: count it a little wider than its cells
    lens = [max(7, min(40, max(min(len(h), 16) + 2, *(len(str(c)) for c in col))))
            for h, *col in zip(table.header, *chunk, strict=True)]
    more = (f"... {len(table.rows) - max_rows} more rows in design.json"
            if len(table.rows) > max_rows else "")
    return draw_table(fig, table.title, table, chunk, y, [n / sum(lens) for n in lens], 16,
                      6.8, more=more, note_chars=190)


def _text_lines(fig: Figure, lines: Sequence[str], fontsize: float, step: float) -> float:
    """``lines`` wrapped at 170 characters from the top of the page; returns the free ``y``."""
    y = 0.9
    for line in lines:
        for w in textwrap.wrap(line, 170):
            fig.text(0.03, y, w, fontsize=fontsize, va="top")
            y -= step
    return y


def _summary_page(d: DesignFolder) -> Figure:
    doc = d.doc
    fig = page(f"Design '{d.name}'", textwrap.shorten(str(doc["study"].get("description", "")),
                                                      150))
    opt = doc["optimizer"]
    t = doc.get("timing", {})
    if opt["method"] == "grid":
        how = f"grid search, points {opt['points']}"
    else:
        how = (f"scipy differential_evolution (vectorised, seed {opt['seed']}, maxiter "
               f"{opt['maxiter']}, popsize {opt['popsize']}, tol {opt['tol']}, init "
               f"{opt['init']}, no polish)")
    lines = [f"Search: {how}.",
             f"Scenarios: every run of the study per problem; duration "
             f"{_fmt(doc['study']['duration'])} s, dt {_fmt(doc['study']['dt'])} s, "
             f"tolerances {_fmt(doc['study']['position_tol'])} m, "
             f"{_fmt(doc['study']['heading_tol'])} rad.",
             f"Evaluations: {t.get('evaluations', '?')} candidates, {t.get('runs', '?')} "
             f"runs ({t.get('executed', '?')} simulated by the last invocation, "
             f"{t.get('reused', '?')} read back); wall time of the last invocation "
             f"{_fmt(t.get('wall_time'), 3)} s ({t.get('executor', '?')}, jobs "
             f"{t.get('jobs', '?')})."]
    if doc.get("pareto"):
        p = doc["pareto"]
        lines.append(f"Second objective: {p['text']} (Pareto front by '{p['method']}').")
    y = _text_lines(fig, lines, 8, 0.022) - 0.01
    for table in design_tables(d):
        y = _draw_table(fig, table, y)
    _summary_bars(fig, d, y)
    _footer(fig, d, "summary")
    return fig


def _summary_bars(fig: Figure, d: DesignFolder, top: float) -> None:
    """The objective at the study's values beside the tuned one, per problem."""
    probs = d.problems
    if top < 0.3 or not probs:
        return
    ax = fig.add_axes((0.08, 0.08, 0.5, top - 0.14))
    xs = range(len(probs))
    base = [float((p.get("baseline") or {}).get("objective", math.nan)) for p in probs]
    tuned = [float(p["objective"]) if p["best"] is not None else math.nan for p in probs]
    ax.bar([x - 0.2 for x in xs], base, width=0.4, color="#bbbbbb", label="study's values")
    ax.bar([x + 0.2 for x in xs], tuned, width=0.4, color="#1f77b4", label="tuned")
    for x, b, t in zip(xs, base, tuned, strict=True):
        for dx, v in ((-0.2, b), (0.2, t)):
            if math.isfinite(v):
                ax.text(x + dx, v, _fmt(v, 3), ha="center", va="bottom", fontsize=6.5)
    ax.set_xticks(list(xs), [p["key"] for p in probs])
    obj = d.doc["objective"]
    ax.set_ylabel(f"{obj['text']} [{_unit(obj['metric'])}]")
    ax.legend(loc="upper right")


SEARCH_ROLES = ("search", "pareto")
"""Roles of the optimiser's own evaluations (:data:`qpguide.design.evaluate.SEARCH_ROLES`):
the convergence plot shows these only."""


def search_evaluations(evs: Sequence[Doc]) -> list[Doc]:
    """The optimiser's evaluations among ``evs`` (not the study's values, not the sweeps),
    in order; a folder written before roles were recorded counts every evaluation."""
    return [e for e in evs if e.get("role", "search") in SEARCH_ROLES]


def _search_page(d: DesignFolder, p: Doc) -> Figure:
    obj = d.doc["objective"]
    fig = page(f"{p['key']}: the search",
               f"objective: {obj['text']} [{_unit(obj['metric'])}]; constraints: "
               f"{'; '.join(d.doc['constraints']) or 'none'}")
    evs = d.of(p["key"])
    ax = fig.add_axes((0.06, 0.1, 0.4, 0.76))
    searched = search_evaluations(evs)
    xs = [float(i) for i in range(len(searched))]
    ys = [float(e["objective"]) for e in searched]
    ok = [bool(e["feasible"]) for e in searched]
    finite = [y for y in ys if math.isfinite(y)]
    top = max(finite) if finite else 1.0
    ax.scatter([x for x, f in zip(xs, ok, strict=True) if f],
               [y for y, f in zip(ys, ok, strict=True) if f], s=10, color="#1f77b4",
               label="feasible")
    ax.scatter([x for x, f in zip(xs, ok, strict=True) if not f],
               [min(y, top) for y, f in zip(ys, ok, strict=True) if not f], s=12,
               marker="x", color="#999999", label="violates a constraint")
    conv = p.get("convergence", [])
    cx = [c["evaluations"] - 1 for c in conv]
    cy = [c["best"] for c in conv]
    ax.step(cx, cy, where="post", color="#d62728", label="best feasible so far")
    chosen = p.get("best_evaluation")
    if chosen and chosen.get("role") not in SEARCH_ROLES and math.isfinite(
            float(chosen["objective"])):
        ax.axhline(float(chosen["objective"]), color="#d62728", linestyle="--",
                   linewidth=0.8, label=f"best design ({found_by(p)})")
    ax.set_xlabel("evaluation of the search (in order)")
    ax.set_ylabel(f"{obj['metric']} ({obj['aggregate']})")
    ax.set_title("convergence of the search (not the baseline, not the sweeps)")
    ax.legend(loc="upper right")
    ax2 = fig.add_axes((0.55, 0.1, 0.4, 0.76))
    names = [v["name"] for v in p["variables"]]
    best = p.get("best") or {}
    base = (p.get("baseline") or {}).get("values") or {}
    if len(names) >= 2:
        a, b = names[0], names[1]
        fe = [e for e in evs if e["feasible"] and math.isfinite(float(e["objective"]))]
        sc = ax2.scatter([e["values"][a] for e in fe], [e["values"][b] for e in fe],
                         c=[e["objective"] for e in fe], s=14, cmap="viridis")
        inf = [e for e in evs if not e["feasible"]]
        ax2.scatter([e["values"][a] for e in inf], [e["values"][b] for e in inf], s=12,
                    marker="x", color="#999999")
        if best:
            ax2.scatter([best[a]], [best[b]], marker="*", s=160, color="#d62728",
                        label="best", zorder=5)
        if base:
            ax2.scatter([base[a]], [base[b]], marker="D", s=40, facecolor="none",
                        edgecolor="k", label="baseline", zorder=5)
        fig.colorbar(sc, ax=ax2, label=obj["metric"])
        _log_scale(ax2, "y", p["variables"][1])
        ax2.set_ylabel(b)
        extra = f" ({', '.join(names[2:])} not shown)" if len(names) > 2 else ""
        ax2.set_title(f"candidates evaluated{extra}; x: violates a constraint")
    else:
        a = names[0]
        ax2.scatter([e["values"][a] for e in evs if e["feasible"]],
                    [e["objective"] for e in evs if e["feasible"]], s=12, color="#1f77b4")
        ax2.scatter([e["values"][a] for e in evs if not e["feasible"]],
                    [min(float(e["objective"]), top) for e in evs if not e["feasible"]],
                    s=12, marker="x", color="#999999")
        if best:
            ax2.axvline(best[a], color="#d62728", label="best")
        ax2.set_ylabel(obj["metric"])
        ax2.set_title("candidates evaluated")
    _log_scale(ax2, "x", p["variables"][0])
    ax2.set_xlabel(a)
    ax2.legend(loc="upper right")
    _footer(fig, d, p["key"])
    return fig


def _log_scale(ax: Axes, which: str, variable: Doc) -> None:
    """Axis ``which`` ("x", "y") on a log scale if ``variable`` has one, its tick labels
    as plain numbers (2, 5, 10), not powers of ten."""
    if variable["scale"] != "log":
        return
    getattr(ax, f"set_{which}scale")("log")
    fmt = FuncFormatter(lambda x, _: f"{x:g}")
    getattr(ax, f"{which}axis").set_major_formatter(fmt)
    getattr(ax, f"{which}axis").set_minor_formatter(fmt)


def _sensitivity_page(d: DesignFolder, p: Doc) -> Figure | None:
    sweeps = p.get("sensitivity") or {}
    if not sweeps:
        return None
    obj = d.doc["objective"]
    by_id = d.by_candidate(p["key"])
    best = p.get("best") or {}
    center_id = p.get("sensitivity_center")
    center = dict(by_id[center_id]["values"]) if center_id in by_id else best
    off = _off_center(p)
    where = (f"the others at the best design ({_values(best)}), the sweeps' centre after "
             f"{_rounds(p)}" if not off else
             f"the others at the sweeps' centre ({_values(center)}); {off}")
    fig = page(f"{p['key']}: sensitivity around the optimum",
               textwrap.fill(f"the objective along each variable, {where}; hollow: violates "
                             "a constraint in some scenario", 150))
    n = len(sweeps)
    variables = {v["name"]: v for v in p["variables"]}
    for i, (name, ids) in enumerate(sweeps.items()):
        w = 0.88 / n
        ax = fig.add_axes((0.06 + i * w, 0.12, w - 0.06, 0.72))
        evs = [by_id[c] for c in ids if c in by_id]
        xs = [e["values"][name] for e in evs]
        ys = [float(e["objective"]) for e in evs]
        ax.plot(xs, ys, color="#1f77b4", linewidth=0.8)
        ax.scatter([x for x, e in zip(xs, evs, strict=True) if e["feasible"]],
                   [y for y, e in zip(ys, evs, strict=True) if e["feasible"]], s=16,
                   color="#1f77b4")
        ax.scatter([x for x, e in zip(xs, evs, strict=True) if not e["feasible"]],
                   [y for y, e in zip(ys, evs, strict=True) if not e["feasible"]], s=16,
                   facecolor="none", edgecolor="#1f77b4")
        if name in best:
            ax.axvline(best[name], color="#d62728", linewidth=0.8,
                       label="best" + ("" if off else " (the sweeps' centre)"))
        if off and name in center:
            ax.axvline(center[name], color="#555555", linewidth=0.8, linestyle="--",
                       label="the sweeps' centre")
        _log_scale(ax, "x", variables[name])
        ax.set_xlabel(name)
        if i == 0:
            ax.set_ylabel(f"{obj['metric']} ({obj['aggregate']}) [{_unit(obj['metric'])}]")
        ax.legend(loc="upper right")
    _footer(fig, d, p["key"])
    return fig


def _pareto_page(d: DesignFolder, p: Doc) -> Figure | None:
    second = d.doc.get("pareto")
    if not second:
        return None
    obj = d.doc["objective"]
    evs = [e for e in d.of(p["key"]) if e["feasible"] and e["second"] is not None]
    by_id = d.by_candidate(p["key"])
    front = [by_id[c] for c in p.get("pareto", []) if c in by_id]
    fig = page(f"{p['key']}: Pareto front",
               f"{obj['text']} against {second['text']}, feasible designs only; the front: "
               f"no other feasible design is better in both ({second['method']})")
    ax = fig.add_axes((0.07, 0.1, 0.55, 0.76))
    ax.scatter([e["second"] for e in evs], [e["objective"] for e in evs], s=10,
               color="#9ecae1", label="feasible designs evaluated")
    ax.plot([e["second"] for e in front], [e["objective"] for e in front], "o-",
            color="#d62728", markersize=4, label="non-dominated")
    base = p.get("baseline")
    if base and base["second"] is not None and base["feasible"]:
        ax.scatter([base["second"]], [base["objective"]], marker="D", s=40,
                   facecolor="none", edgecolor="k", label="baseline", zorder=5)
    ax.set_xlabel(f"{second['metric']} ({second['aggregate']})")
    ax.set_ylabel(f"{obj['metric']} ({obj['aggregate']})")
    ax.legend(loc="upper right")
    names = [v["name"] for v in p["variables"]]
    rows = [[_fmt(e["second"]), _fmt(e["objective"]),
             *(_fmt(e["values"][n]) for n in names)] for e in front]
    header = [second["metric"], obj["metric"], *names]
    tx = fig.add_axes((0.66, 0.1, 0.31, 0.76))
    tx.axis("off")
    tx.set_title("the non-dominated designs")
    if rows:
        tab = tx.table(cellText=rows[:30], colLabels=header, cellLoc="right",
                       bbox=Bbox.from_bounds(0, max(0.0, 1 - 0.04 * (len(rows[:30]) + 1)),
                                             1, min(1.0, 0.04 * (len(rows[:30]) + 1))))
        tab.auto_set_font_size(False)
        tab.set_fontsize(6.8)
    _footer(fig, d, p["key"])
    return fig


def _scenario_page(d: DesignFolder, p: Doc) -> Figure:
    fig = page(f"{p['key']}: the best and the baseline design on every scenario")
    y = 0.9
    y = _draw_table(fig, scenario_table(d, p), y, max_rows=12)
    if p.get("baseline"):
        _draw_table(fig, scenario_table(d, p, "baseline"), y, max_rows=12)
    _footer(fig, d, p["key"])
    return fig


def _appendix_page(d: DesignFolder) -> Figure:
    fig = page("Appendix: the design as run, and provenance")
    env = d.environment
    prov = env.get("provenance", {}) if isinstance(env.get("provenance"), dict) else {}
    lines = [f"Study file: {d.doc['study']['source']}",
             f"Runs: {prov.get('text', 'unknown')}",
             f"git revision: {env.get('git_revision', 'unknown')}; date "
             f"{env.get('date', 'unknown')}",
             "Versions: " + ", ".join(f"{k} {v}" for k, v in
                                      sorted(dict(env.get("versions", {})).items())),
             "Tuned study files: " + ", ".join(str(p.get("tuned_study")) for p in d.problems
                                               if p.get("tuned_study")),
             "Every evaluation: evaluations.json / evaluations.csv; every run: "
             "evaluations/runs/<candidate>.<run id>.json and .npz."]
    y = _text_lines(fig, lines, 7.5, 0.02) - 0.02
    design = json.dumps({k: d.doc[k] for k in ("objective", "constraints", "optimizer",
                                                "pareto", "sensitivity")}, indent=1)
    body = design.splitlines()[:60]
    fig.text(0.03, y, "\n".join(body), fontsize=6.0, family="monospace", va="top")
    _footer(fig, d, "appendix")
    return fig


def design_pages(d: DesignFolder) -> Iterator[tuple[str, Figure]]:
    """``(section, figure)`` of every page of the design report, in order."""
    yield "summary", _summary_page(d)
    for p in d.problems:
        yield f"{p['key']}: search", _search_page(d, p)
        for kind, fig in (("sensitivity", _sensitivity_page(d, p)),
                          ("pareto", _pareto_page(d, p))):
            if fig is not None:
                yield f"{p['key']}: {kind}", fig
        yield f"{p['key']}: scenarios", _scenario_page(d, p)
    yield "appendix", _appendix_page(d)


def _date(d: DesignFolder) -> datetime.datetime:
    text = str(d.environment.get("date", ""))
    try:
        return datetime.datetime.strptime(text, "%Y-%m-%d %H:%M:%S UTC").replace(
            tzinfo=datetime.UTC)
    except ValueError:
        return datetime.datetime(2000, 1, 1, tzinfo=datetime.UTC)


def write_design_pdf(folder: str | Path, pdf: str | Path) -> tuple[int, list[str]]:
    """Write the design report of ``folder`` to ``pdf`` (atomically); returns the number
    of pages and the section of each."""
    from qpguide.version import __version__

    d = DesignFolder(folder)
    date = _date(d)
    metadata = {"Title": f"qpguide design report: {d.name}", "Author": "qpguide",
                "Subject": str(d.doc["study"].get("description", ""))[:200],
                "Creator": f"qpguide {__version__}",
                "Producer": f"matplotlib {matplotlib.__version__}",
                "CreationDate": date, "ModDate": date}
    sections: list[str] = []
    buf = io.BytesIO()
    with matplotlib.rc_context(cast(Any, RC)), PdfPages(buf, metadata=metadata) as pages:
        for section, fig in design_pages(d):
            sections.append(section)
            pages.savefig(fig)
    atomic_write(Path(pdf), buf.getvalue())
    return len(sections), sections
