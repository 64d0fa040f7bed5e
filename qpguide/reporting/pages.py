"""The pages of a study report, each a matplotlib figure built from a results folder.

Order: title; one robot page per robot; per scenario (robot, reference,
initial condition, plant) a page of paths and errors, one of wheel speeds and
one of task weights and capacities; per scenario of random initial
conditions the box plots of settling times and the error envelopes; then the
comparison tables and the findings.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from matplotlib.figure import Figure

from qpguide.reporting import tables as tb
from qpguide.reporting.overview_pages import robot_page, title_page
from qpguide.reporting.results import Results
from qpguide.reporting.scenario_pages import paths_page, random_pages, weights_page, wheels_page
from qpguide.reporting.style import variant_styles
from qpguide.reporting.table_pages import findings_pages, gap_pages, tables_pages

__all__ = ["report_pages"]

Row = dict[str, Any]


def report_pages(res: Results) -> Iterator[tuple[str, Figure]]:
    """``(section, figure)`` for every page, in order."""
    rows = res.rows
    styles = variant_styles(tb.variant(r) for r in rows)
    yield "title", title_page(res)
    for name in res.robots():
        yield "robot", robot_page(res, name)
    scenarios: dict[tuple[str, str, str, str], list[Row]] = {}
    for r in rows:
        scenarios.setdefault(tb.scenario_of(r), []).append(r)
    for key, rs in scenarios.items():
        if key[2] == "random":
            for fig in random_pages(res, key, rs, styles):
                yield "random", fig
            continue
        for make in (paths_page, wheels_page, weights_page):
            page = make(res, key, rs, styles)
            if page is not None:
                yield "scenario", page
        res.forget()
    tables = [tb.feasibility_table(res.feasibility), *tb.metrics_tables(rows),
              tb.order_table(rows), tb.solver_table(rows)]
    failures = tb.failure_table(rows)
    if failures is not None:
        tables.append(failures)
    for fig in tables_pages(res, tables):
        yield "table", fig
    for fig in findings_pages(res):
        yield "findings", fig
    for fig in gap_pages(res):
        yield "gap", fig
