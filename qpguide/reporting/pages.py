"""The body pages of a study report as :class:`PageTask` pieces, each drawn from the
results folder alone (:func:`draw_task`), so that processes can draw them in any order:
the robot pages, the pages of each scenario, then the sections of :data:`_SECTIONS`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from matplotlib.figure import Figure

from qpguide.errors import StudyError
from qpguide.reporting import tables as tb
from qpguide.reporting.appendix_pages import model_pages, provenance_page, setup_pages
from qpguide.reporting.overview_pages import robot_groups, robot_page
from qpguide.reporting.results import Results
from qpguide.reporting.scenario_pages import (
    paths_page,
    phase_page,
    random_pages,
    weights_page,
    wheels_page,
)
from qpguide.reporting.style import variant_styles
from qpguide.reporting.sweep_pages import sweep_pages
from qpguide.reporting.table_pages import findings_pages, gap_pages, tables_pages

__all__ = ["PageTask", "page_tasks", "draw_task", "task_entries"]

Key = tuple[str, str, str, str]

_SCENARIO_PAGES = {"paths": paths_page, "phase": phase_page, "wheels": wheels_page,
                   "weights": weights_page}
Pages = Callable[[Results], Iterator[Figure]]
_SECTIONS: dict[str, tuple[str, str, Pages]] = {
    "sweeps": ("Sweeps of plant options", "sweeps", sweep_pages),
    "tables": ("Comparison tables", "table", lambda res: tables_pages(res, _tables(res))),
    "findings": ("Findings (generated from the metrics table)", "findings", findings_pages),
    "gap": ("Why the paper's law is conservative: one step per sigma run", "gap", gap_pages),
    "setup": ("Appendix A: the study as run", "appendix", setup_pages),
    "models": ("Appendix B: robot models", "appendix", model_pages),
    "provenance": ("Appendix C: provenance", "appendix",
                   lambda res: iter([provenance_page(res)]))}
"""``kind: (contents entry, section, what draws its pages)`` of the pages after the
scenarios, in order."""


@dataclass(frozen=True)
class PageTask:
    """The pages of one ``kind`` (``"robot"``, ``"random"``, a key of
    :data:`_SCENARIO_PAGES` or of :data:`_SECTIONS`) for one robot or scenario ``key``.

    ``entry`` is the contents entry of its first page, listed only if the task draws a
    page unless ``entry_always``; ``same``: the other robots a robot page stands for
    (:func:`~qpguide.reporting.overview_pages.robot_groups`).
    """

    kind: str
    section: str
    entry: str | None = None
    entry_always: bool = False
    robot: str = ""
    same: tuple[str, ...] = ()
    key: Key = ("", "", "", "")


def page_tasks(res: Results) -> list[PageTask]:
    """The tasks of the body, in page order (:func:`draw_task` draws one)."""
    tasks = [PageTask("robot", "robot", ("Robot " if len(group) == 1 else "Robots ")
                      + ", ".join(f"'{n}'" for n in group) + ": geometry, Lemma 1, feasible "
                      "twists", True, robot=group[0], same=group[1:])
             for group in robot_groups(res)]
    for key in dict.fromkeys(tb.scenario_of(r) for r in res.rows):
        title = tb.scenario_title(key).capitalize()
        if key[2] == "random":
            tasks.append(PageTask("random", "random", title, True, key=key))
            continue
        tasks += [PageTask(kind, "scenario", title if i == 0 else None, i == 0, key=key)
                  for i, kind in enumerate(_SCENARIO_PAGES)]
    tasks += [PageTask(kind, section, title) for kind, (title, section, _) in _SECTIONS.items()]
    return tasks


CSV_TABLES = {"metrics": "metrics_of_every_run.csv", "solver": "solver_per_plant.csv"}
"""File names, in ``tables/`` of the results folder, of the long tables the PDF summarises."""


def _to_csv(res: Results, table: tb.Table, name: str) -> str:
    """Write ``table`` into the results folder; the sentence that names the file."""
    try:
        res.folder.write_report_table(name, tb.table_csv(table))
    except StudyError as exc:
        return (f"The whole table could not be written into the results folder ({exc}); "
                "metrics.csv there holds every metric of every run.")
    return f"Every row: tables/{name} in the results folder."


def _tables(res: Results) -> list[tb.Table]:
    """The tables of the report; long ones are written as CSV into the results folder
    (:data:`CSV_TABLES`) and summarised here (medians per group, the extreme runs)."""
    rows = res.rows
    period = float(res.study.get("dt", 0.01))
    per_scenario = tb.metrics_tables(rows)
    named = [t for t, r in zip(per_scenario, dict.fromkeys(tb.scenario_of(r) for r in rows),
                               strict=True) if r[2] != "random"]
    random = [t for t in per_scenario if t not in named]
    if tb.is_long(named):
        where = _to_csv(res, tb.scenario_metrics_table(rows), CSV_TABLES["metrics"])
        medians = tb.group_medians_table(rows)
        extremes = tb.extreme_runs_table(rows)
        per_scenario = [dataclasses.replace(medians, note=f"{where} {medians.note}"),
                        dataclasses.replace(extremes, note=f"{where} {extremes.note}"),
                        *random]
    solver = tb.solver_table(rows, period)
    if tb.is_long([solver]):
        where = _to_csv(res, solver, CSV_TABLES["solver"])
        summary = tb.solver_table(rows, period, per_plant=False)
        solver = dataclasses.replace(summary, title=f"{summary.title}, over every plant",
                                     note=f"{where} {summary.note}")
    tables = [tb.feasibility_table(res.feasibility), *per_scenario,
              tb.order_table(rows), solver]
    failures = tb.failure_table(rows)
    if failures is not None:
        tables.append(failures)
    return tables


def _figures(res: Results, task: PageTask) -> Iterator[Figure]:
    if task.kind == "robot":
        yield robot_page(res, task.robot, task.same)
    elif task.kind in _SCENARIO_PAGES or task.kind == "random":
        rows = [r for r in res.rows if tb.scenario_of(r) == task.key]
        styles = variant_styles(tb.variant(r) for r in res.rows)
        if task.kind == "random":
            yield from random_pages(res, task.key, rows, styles)
        else:
            fig = _SCENARIO_PAGES[task.kind](res, task.key, rows, styles)
            if fig is not None:
                yield fig
    elif task.kind in _SECTIONS:
        yield from _SECTIONS[task.kind][2](res)
    else:
        raise ValueError(f"unknown page task {task.kind!r}")


def draw_task(res: Results, task: PageTask, keep: bool = False) -> Iterator[Figure]:
    """The pages of ``task``; the time series it read are released once it is done,
    unless ``keep`` (the next task draws the same runs)."""
    try:
        yield from _figures(res, task)
    finally:
        if not keep:
            res.forget()


def task_entries(task: PageTask, first: int, count: int) -> list[tuple[str, int]]:
    """The contents entry of ``task`` (none or one) as ``(title, page index)``, given the
    index ``first`` of its first page and the number ``count`` of its pages."""
    if task.entry is None or not (task.entry_always or count > 0):
        return []
    return [(task.entry, first)]

