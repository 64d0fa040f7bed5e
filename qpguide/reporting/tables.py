"""Tables of a study from the rows of ``metrics.csv``: printed by ``qpguide run``
(:func:`to_text`), drawn in the PDF."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from qpguide.metrics import TRIVIAL
from qpguide.reporting.style import variant_name
from qpguide.sim.plants.mujoco_ import SLIPPING_RATIO
from qpguide.util.text_table import format_table

__all__ = ["Table", "observed_order", "scenario_of", "metrics_tables", "order_table",
           "solver_table", "feasibility_table", "failure_table", "to_text", "variant",
           "LONG_TABLE_ROWS", "is_long", "table_csv", "scenario_metrics_table",
           "group_medians_table", "extreme_runs_table"]

Row = dict[str, Any]
T = TypeVar("T")

BOUND_SLACK = 1e-9
"""``max |qdot|/qmax`` above ``1 + BOUND_SLACK`` counts as a violated wheel limit."""


@dataclass(frozen=True)
class Table:
    """A titled table of strings; ``note`` explains columns or flags."""

    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""
    align_left: int = 2
    """Number of leading text columns (left-aligned in the PDF)."""
    highlight: list[int] = field(default_factory=list)
    """Indices of rows to emphasise (e.g. violations)."""


def scenario_of(row: Row) -> tuple[str, str, str, str]:
    """``(robot, reference, initial, plant)``; random initial conditions form one scenario."""
    init = "random" if row["initial_kind"] == "random" else row["initial"]
    return (row["robot"], row["reference"], init, row["plant"])


def scenario_title(key: tuple[str, str, str, str]) -> str:
    robot, ref, init, plant = key
    init_txt = "random initial conditions" if init == "random" else f"initial '{init}'"
    return f"robot {robot}, reference '{ref}', {init_txt}, {plant} plant"


def observed_order(row: Row) -> str:
    """The convergence order the run tests (``row["order"]``), ``"trivial"`` when none; a
    row without it (built by hand) is trivial when one error never left its tolerance."""
    if "order" in row:
        return str(row["order"])
    if row["settle_position"] == 0.0 or row["settle_heading"] == 0.0:
        return TRIVIAL
    return str(row["first"])


def successful(rows: Iterable[Row]) -> list[Row]:
    """The rows of the runs that did not raise (``status`` ``"ok"``)."""
    return [r for r in rows if r["status"] == "ok"]


def variant(row: Row) -> tuple[str, str]:
    """``(label, priority)``: one line of a comparison."""
    return (row["label"], row["priority"])


def group_rows(rows: Iterable[T], key: Callable[[T], Any]) -> dict[Any, list[T]]:
    """The rows by ``key(row)``, groups and rows in first-seen order."""
    out: dict[Any, list[T]] = {}
    for r in rows:
        out.setdefault(key(r), []).append(r)
    return out


def _f(v: float, fmt: str = "{:.2f}", nan: str = "-") -> str:
    return nan if (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def _finite(v: Any) -> bool:
    return isinstance(v, float | int) and math.isfinite(v)


def _settle(v: float) -> str:
    return _f(v, "{:.2f}", "never")


def _us(v: float) -> str:
    return _f(v * 1e6, "{:.1f}")


def _pct(v: float) -> str:
    return _f(100.0 * v, "{:.0f}")


METRICS_HEADER = ["law", "priority", "ts_r [s]", "ts_phi [s]", "first", "IAE_r", "IAE_phi",
                  "e_r peak", "e_r grow", "e_phi peak", "e_phi grow", "|q|/qmax", "sat %",
                  "fallbk", "cmd us"]

NO_SLIP_TRACTION_NOTE = ("traction peak (no-slip dynamic plant): largest demanded ground force "
                         "over mu times the normal load (> 1: a wheel would slip).")
CONTACT_TRACTION_NOTE = ("traction peak (contact physics): largest ratio over the run of a "
                         "wheel's tangential contact impulse over a step to mu times its "
                         "normal impulse (1: the wheel slips).")
SLIP_NOTE = "slip rms: root mean square of the wheels' slip speeds [mm/s]."

METRICS_NOTE = ("ts: settling time into the tolerance ('never': not settled by the end); "
                "first: task that settled first ('trivial': one error started within "
                "order_margin tolerances, so the run does not test the order); "
                "IAE: integral of |error| [m s], [rad s]; "
                "peak: largest error [m], [rad]; grow: largest minus initial error; "
                "|q|/qmax: largest commanded wheel speed over its limit (> 1: limit violated); "
                "sat %: steps on which the law limited the command; fallbk: solver fallbacks; "
                "cmd us: median wall time of one command call [us].")


def _metrics_row(r: Row) -> list[str]:
    if r["status"] != "ok":
        return [r["label"], r["priority"], "FAILED", r["error"][:60], *[""] * 11]
    return [r["label"], r["priority"], _settle(r["settle_position"]),
            _settle(r["settle_heading"]), observed_order(r), _f(r["iae_position"]),
            _f(r["iae_heading"]), _f(r["peak_e_r"], "{:.3f}"), _f(r["growth_e_r"], "{:.3f}"),
            _f(r["peak_e_phi"], "{:.3f}"), _f(r["growth_e_phi"], "{:.3f}"),
            _f(r["max_bound_ratio"], "{:.3f}"), _pct(r["saturated_fraction"]),
            str(r["fallbacks"]), _us(r["cmd_time_median"])]


RANDOM_HEADER = ["law", "priority", "runs", "settled", "as expected", "ts_r med [s]",
                 "ts_r max [s]", "ts_phi med [s]", "ts_phi max [s]", "IAE_r med",
                 "IAE_phi med", "|q|/qmax", "sat %", "fallbk", "cmd us"]

RANDOM_NOTE = ("Over the random initial conditions: settled: runs where both errors "
               "settled; as expected: runs where the high-priority task settled first, of the "
               "runs that test the order (baselines: '-'); med/max over settled runs; "
               "|q|/qmax: largest over all runs; sat %: mean over runs; other columns as in "
               "the metrics tables.")


def nanmedian(vals: Iterable[float]) -> float:
    """Median of the non-NaN values (NaN if none)."""
    a = np.asarray([v for v in vals if not math.isnan(v)], dtype=float)
    return float(np.median(a)) if a.size else math.nan


def _nanmax(vals: Sequence[float]) -> float:
    a = np.asarray([v for v in vals if not math.isnan(v)], dtype=float)
    return float(a.max()) if a.size else math.nan


def _random_row(label: str, prio: str, rs: list[Row]) -> list[str]:
    ok = successful(rs)
    settled = [r for r in ok if r["first"] != "unsettled"]
    tested = [r for r in ok if observed_order(r) != TRIVIAL]
    expected = "-" if prio == "none" else f"{sum(r['first'] == prio for r in tested)}/" \
        f"{len(tested)}"
    return [label, prio, f"{len(ok)}/{len(rs)}", str(len(settled)), expected,
            _settle(nanmedian([r["settle_position"] for r in ok])),
            _settle(_nanmax([r["settle_position"] for r in ok])),
            _settle(nanmedian([r["settle_heading"] for r in ok])),
            _settle(_nanmax([r["settle_heading"] for r in ok])),
            _f(nanmedian([r["iae_position"] for r in ok])),
            _f(nanmedian([r["iae_heading"] for r in ok])),
            _f(_nanmax([r["max_bound_ratio"] for r in ok]), "{:.3f}"),
            _pct(float(np.mean([r["saturated_fraction"] for r in ok])) if ok else math.nan),
            str(sum(int(r["fallbacks"]) for r in ok)),
            _us(nanmedian([r["cmd_time_median"] for r in ok]))]


def metrics_tables(rows: Sequence[Row]) -> list[Table]:
    """One table per scenario: a line per run of a named start, per law over random ones."""
    out = []
    for key, rs in group_rows(rows, scenario_of).items():
        violated = [i for i, r in enumerate(rs) if r["status"] == "ok"
                    and r["max_bound_ratio"] > 1.0 + BOUND_SLACK]
        if key[2] == "random":
            groups = group_rows(rs, variant)
            body = [_random_row(lab, prio, g) for (lab, prio), g in groups.items()]
            out.append(Table(f"Metrics: {scenario_title(key)} ({len(rs)} runs)",
                             RANDOM_HEADER, body, RANDOM_NOTE))
        else:
            header, body, note = METRICS_HEADER, [_metrics_row(r) for r in rs], METRICS_NOTE
            if any(_finite(r.get("traction_peak", math.nan)) for r in rs):
                header = [*header, "traction peak"]
                body = [[*b, _f(r.get("traction_peak", math.nan))]
                        for b, r in zip(body, rs, strict=True)]
                if any(_finite(r.get("slip_rms", math.nan)) for r in rs):
                    header = [*header, "slip rms [mm/s]"]
                    body = [[*b, _f(1e3 * r.get("slip_rms", math.nan), "{:.1f}")]
                            for b, r in zip(body, rs, strict=True)]
                    note += f" {CONTACT_TRACTION_NOTE} {SLIP_NOTE}"
                else:
                    note += f" {NO_SLIP_TRACTION_NOTE}"
                violated = sorted(set(violated) | {i for i, r in enumerate(rs)
                                                   if traction_exceeded(r)})
                if violated:
                    note += " Shaded: the wheel bound was violated or a wheel slipped."
            elif violated:
                note += " Shaded: the wheel bound was violated."
            out.append(Table(f"Metrics: {scenario_title(key)}", header, body, note,
                             highlight=violated))
    return out


LONG_TABLE_ROWS = 40
"""Body rows above which tables go to a CSV file of the results folder and the PDF
shows their summary (:func:`is_long`)."""


def is_long(tables: Sequence[Table]) -> bool:
    """Whether ``tables`` together hold more than :data:`LONG_TABLE_ROWS` body rows."""
    return sum(len(t.rows) for t in tables) > LONG_TABLE_ROWS


def table_csv(table: Table) -> str:
    """``table`` as CSV text: its header, then its rows."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table.header)
    w.writerows(table.rows)
    return buf.getvalue()


SCENARIO_HEADER = ["robot", "reference", "initial", "plant"]


def scenario_metrics_table(rows: Sequence[Row]) -> Table:
    """Every run of a named start in one table: its scenario, then the columns of
    :func:`metrics_tables` (traction columns empty where the plant has none)."""
    named = [r for r in rows if r["initial_kind"] != "random"]
    header = [*SCENARIO_HEADER, *METRICS_HEADER, "traction peak", "slip rms [mm/s]"]
    body = [[*scenario_of(r), *_metrics_row(r),
             _f(r.get("traction_peak", math.nan), nan=""),
             _f(1e3 * r.get("slip_rms", math.nan), "{:.1f}", nan="")] for r in named]
    return Table("Metrics of every run", header, body, METRICS_NOTE, align_left=6)


def _high_settle(r: Row) -> float:
    """The high-priority task's settling time (both tasks for a law without priorities);
    ``inf``: it never settled."""
    if r["priority"] == "none":
        t = max(r["settle_position"], r["settle_heading"])
    else:
        t = r[f"settle_{r['priority']}"]
    return math.inf if math.isnan(t) else float(t)


def _group_line(name: str, rs: Sequence[Row]) -> list[str]:
    ok = successful(rs)
    tested = [r for r in ok if r["priority"] != "none" and observed_order(r) != TRIVIAL]
    slip = [r.get("slip_rms", math.nan) for r in ok]
    over = [r for r in ok if _finite(r.get("traction_peak", math.nan))]
    return [name, str(len(ok)),
            f"{sum(r['first'] == r['priority'] for r in tested)}/{len(tested)}",
            str(sum(not math.isfinite(_high_settle(r)) for r in ok)),
            _settle(nanmedian([r["settle_position"] for r in ok])),
            _settle(nanmedian([r["settle_heading"] for r in ok])),
            _f(nanmedian([r["iae_position"] for r in ok])),
            _f(nanmedian([r["iae_heading"] for r in ok])),
            _f(_nanmax([r["growth_e_r"] for r in ok]), "{:.3f}"),
            _f(_nanmax([r["max_bound_ratio"] for r in ok]), "{:.3f}"),
            f"{sum(traction_exceeded(r) for r in over)}/{len(over)}" if over else "-",
            _f(1e3 * nanmedian(slip), "{:.1f}")]


def group_medians_table(rows: Sequence[Row]) -> Table:
    """Medians of the runs of named starts per law and priority, then per value of each
    scenario axis (robot, reference, initial condition, plant) with more than one value."""
    named = [r for r in rows if r["initial_kind"] != "random"]
    body = [_group_line(f"law {variant_name(*v)}", rs)
            for v, rs in group_rows(named, variant).items()]
    for i, axis in enumerate(SCENARIO_HEADER):
        groups = group_rows(named, lambda r: scenario_of(r)[i])  # noqa: B023 - used at once
        if len(groups) > 1:
            body += [_group_line(f"{axis} {k}", rs) for k, rs in groups.items()]
    return Table(
        f"Medians per group over the {len(named)} runs of named starts",
        ["group", "runs", "high first", "high never", "ts_r med [s]", "ts_phi med [s]",
         "IAE_r med", "IAE_phi med", "e_r grow max", "|q|/qmax max", "slipped",
         "slip rms med [mm/s]"], body,
        "high first: runs where the high-priority task settled first, of those of a "
        "task-priority law that test the order; high never: runs whose high-priority task "
        "(both, for a law without priorities) never settled; med: median over the runs "
        "(settled runs for ts); slipped: runs where a wheel slipped or would have "
        "(traction peak at the plant's threshold), of those with a traction column; other "
        "columns as in the metrics tables.", align_left=1)


def extreme_runs_table(rows: Sequence[Row], n: int = 5) -> Table:
    """The ``n`` runs of named starts whose high-priority task settled latest (or never)
    and the ``n`` where it settled soonest."""
    named = [r for r in rows if r["initial_kind"] != "random" and r["status"] == "ok"]
    ranked = sorted(named, key=lambda r: (_high_settle(r), r["iae_position"]
                                          + r["iae_heading"]))
    worst = ranked[::-1][:n]
    best = [r for r in ranked[:n] if all(r is not w for w in worst)]
    header = ["", *SCENARIO_HEADER[1:], "law", "priority", "ts_r [s]", "ts_phi [s]", "first",
              "IAE_r", "IAE_phi", "e_r grow", "|q|/qmax", "slip rms [mm/s]"]
    body = [[kind, *scenario_of(r)[1:], r["label"], r["priority"],
             _settle(r["settle_position"]), _settle(r["settle_heading"]), observed_order(r),
             _f(r["iae_position"]), _f(r["iae_heading"]), _f(r["growth_e_r"], "{:.3f}"),
             _f(r["max_bound_ratio"], "{:.3f}"),
             _f(1e3 * r.get("slip_rms", math.nan), "{:.1f}")]
            for kind, rs in (("latest", worst), ("soonest", best)) for r in rs]
    robots = {r["robot"] for r in named}
    title = (f"The {len(worst)} runs whose high-priority task settled latest and the "
             f"{len(best)} where it settled soonest"
             + (f" (robot {next(iter(robots))})" if len(robots) == 1 else ""))
    if len(robots) > 1:
        header.insert(1, "robot")
        body = [[b[0], r["robot"], *b[1:]] for b, r in
                zip(body, [*worst, *best], strict=True)]
    return Table(title, header, body,
                 "Ranked by the settling time of the high-priority task (both tasks for a law "
                 "without priorities; 'never' last), ties by IAE_r + IAE_phi.", align_left=6)


def traction_exceeded(r: Row) -> bool:
    """The run slipped or would have: on contact physics (``plant_type`` ``"mujoco"``, or a
    slip column) the traction ratio reached :data:`~qpguide.sim.plants.mujoco_.SLIPPING_RATIO`;
    on the no-slip dynamic plant the demanded ground force exceeded ``mu N``."""
    peak = r.get("traction_peak", math.nan)
    if not isinstance(peak, float | int) or math.isnan(peak):
        return False
    contact = r.get("plant_type") == "mujoco" or _finite(r.get("slip_rms", math.nan))
    return bool(peak >= SLIPPING_RATIO) if contact else bool(peak > 1.0)


def order_table(rows: Sequence[Row]) -> Table:
    """Convergence order: the expected high-priority task against the one that settled first."""
    body = []
    for (label, prio), rs in group_rows(rows, variant).items():
        ok = successful(rs)
        count = {k: sum(observed_order(r) == k for r in ok)
                 for k in ("position", "heading", "tie", "unsettled", TRIVIAL)}
        tested = len(ok) - count[TRIVIAL]
        expected = "-" if prio == "none" else f"{count.get(prio, 0)} of {tested}"
        body.append([label, prio, str(len(ok)), str(count["position"]), str(count["heading"]),
                     str(count["tie"]), str(count["unsettled"]), str(count[TRIVIAL]),
                     expected])
    return Table("Convergence order over all runs: expected high-priority task vs observed",
                 ["law", "expected first", "runs", "position first", "heading first", "tie",
                  "unsettled", "trivial", "as expected"], body,
                 "A law with priority p is expected to settle task p first (docs/method.md section "
                 "4); laws without priorities have no expectation. 'unsettled': at least one "
                 "error did not settle by the end; 'trivial': one error started within "
                 "order_margin times its tolerance ([tolerances] order_margin of the study, "
                 "default 10; qpguide.metrics.decided_order), so the run does not test the "
                 "order (not counted in 'as expected' nor in the first two counts).")


def solver_table(rows: Sequence[Row], period: float | None = None,
                 per_plant: bool = True) -> Table:
    """Command time and solver fallbacks per law, priority and plant (``per_plant``
    False: over every plant, the plant column reading "all"); a line whose worst
    99th-percentile command time exceeds the guidance ``period`` [s] is shaded."""
    body: list[list[str]] = []
    slow: list[int] = []
    groups = group_rows(rows, lambda r: (*variant(r), r["plant"] if per_plant else "all"))
    for (label, prio, plant), rs in groups.items():
        ok = successful(rs)
        fb = [int(r["fallbacks"]) for r in ok]
        warned = sum(int(r["n_warnings"]) > 0 for r in rs if _finite(r.get("n_warnings")))
        p99 = _nanmax([r["cmd_time_p99"] for r in ok])
        if period is not None and p99 > period:
            slow.append(len(body))
        body.append([label, prio, plant, str(len(ok)), str(len(rs) - len(ok)), str(sum(fb)),
                     str(sum(f > 0 for f in fb)), str(warned),
                     _us(nanmedian([r["cmd_time_median"] for r in ok])), _us(p99),
                     _f(sum(r["wall_time"] for r in rs), "{:.2f}")])
    note = ("cmd median: median over runs of the per-run median time of one command call; "
            "cmd p99 max: worst per-run 99th percentile; run wall: summed wall time of the "
            "runs (simulation included); warnings raised during a run are in its record, "
            "runs/<id>.json. Times are measured, not deterministic. A batched run's command "
            "time is its share of the batch's time per step (with the compiled kernel, of "
            "the whole step, the same at every step).")
    if slow:
        note += (f" {SLOW_NOTE.format(period=1e3 * period if period is not None else 0.0)}")
    return Table("Solver time and fallbacks", ["law", "priority", "plant", "runs ok", "failed",
                 "fallbacks", "runs w/ fallback", "runs w/ warning", "cmd median [us]",
                 "cmd p99 max [us]", "run wall [s]"], body, note, align_left=3, highlight=slow)


SLOW_NOTE = ("Shaded: the 99th-percentile command time exceeds the guidance period "
             "({period:g} ms), so at this period the law would miss deadlines in real time on "
             "this machine.")


def feasibility_table(feasibility: Sequence[dict[str, Any]]) -> Table:
    """Eqs. (36)-(37) per robot and reference."""
    body, bad = [], []
    for i, f in enumerate(feasibility):
        body.append([f["robot"], f["reference"], f"{f['position_load']:.3f}",
                     f"{f['position_time']:.2f}", f"{f['heading_load']:.3f}",
                     f"{f['heading_time']:.2f}", "hold" if f["feasible"] else "VIOLATED"])
        if not f["feasible"]:
            bad.append(i)
    return Table("Feasibility of the references, eqs. (36)-(37)",
                 ["robot", "reference", "position load", "at t [s]", "heading load",
                  "at t [s]", "eqs. (36)-(37)"], body,
                 "Load: largest wheel speed the feed-forward alone needs, as a fraction of the "
                 "limit (position: worst case over the robot heading). The guarantee needs "
                 "both below 0.5." + (" Shaded: the condition does not hold." if bad else ""),
                 highlight=bad)


def failure_table(rows: Sequence[Row]) -> Table | None:
    """Runs that raised, with their error (``None`` if every run succeeded)."""
    bad = [r for r in rows if r["status"] != "ok"]
    if not bad:
        return None
    return Table("Failed runs", ["run id", "error"],
                 [[r["run_id"], r["error"][:120]] for r in bad], align_left=2)


def to_text(table: Table) -> str:
    """Plain-text form: title and aligned columns; a shaded row of the PDF ends in ``!!``."""
    if not table.highlight:
        return f"{table.title}\n{format_table(table.header, table.rows)}"
    rows = [[*r, "!!" if i in table.highlight else ""] for i, r in enumerate(table.rows)]
    return f"{table.title}\n{format_table([*table.header, ''], rows)}"


TRACTION_NOTE = f"{NO_SLIP_TRACTION_NOTE} {CONTACT_TRACTION_NOTE} {SLIP_NOTE}"
"""Key of the traction and slip columns, for the terminal (any plant)."""

HIGHLIGHT_NOTE = ("!! (shaded in the PDF): in a metrics table, the law violated the wheel "
                  "bound or a wheel slipped (traction peak at or above the plant's slip "
                  "threshold); in the feasibility table, eqs. (36)-(37) do not hold; in the "
                  "solver table, the 99th-percentile command time exceeds the guidance "
                  "period.")
"""Key of the ``!!`` mark of :func:`to_text`."""
