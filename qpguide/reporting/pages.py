"""The body pages of a study report, each a matplotlib figure built from a results folder.

Order: one robot page per robot; per scenario (robot, reference, initial
condition, plant) a page of paths and errors, the error phase plot, one of
wheel speeds and one of task weights and capacities; per scenario of random initial conditions the
box plots of settling times and the error envelopes; the comparison tables,
the findings, the conservatism step; the appendix (the study as run, the
robot models, provenance). :mod:`qpguide.reporting.pdf` puts the summary and
the contents (:mod:`qpguide.reporting.summary_pages`) in front.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from matplotlib.figure import Figure

from qpguide.reporting import tables as tb
from qpguide.reporting.appendix_pages import model_pages, provenance_page, setup_pages
from qpguide.reporting.overview_pages import robot_page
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

__all__ = ["report_pages"]

Row = dict[str, Any]


def report_pages(res: Results, toc: list[tuple[str, int]] | None = None
                 ) -> Iterator[tuple[str, Figure]]:
    """``(section, figure)`` for every body page, in order.

    Parameters
    ----------
    res : Results
        The results folder.
    toc : list, optional
        Filled with ``(entry title, index of its first page)`` as pages are
        yielded (indices count the body pages from 0).
    """
    rows = res.rows
    styles = variant_styles(tb.variant(r) for r in rows)
    n = 0
    entries = toc if toc is not None else []

    def entry(title: str) -> None:
        entries.append((title, n))

    for name in res.robots():
        entry(f"Robot '{name}': geometry, Lemma 1, feasible twists")
        yield "robot", robot_page(res, name)
        n += 1
    scenarios: dict[tuple[str, str, str, str], list[Row]] = {}
    for r in rows:
        scenarios.setdefault(tb.scenario_of(r), []).append(r)
    for key, rs in scenarios.items():
        entry(tb.scenario_title(key).capitalize())
        if key[2] == "random":
            for fig in random_pages(res, key, rs, styles):
                yield "random", fig
                n += 1
            continue
        for make in (paths_page, phase_page, wheels_page, weights_page):
            page = make(res, key, rs, styles)
            if page is not None:
                yield "scenario", page
                n += 1
        res.forget()
    period = float(res.study.get("dt", 0.01))
    tables = [tb.feasibility_table(res.feasibility), *tb.metrics_tables(rows),
              tb.order_table(rows), tb.solver_table(rows, period)]
    failures = tb.failure_table(rows)
    if failures is not None:
        tables.append(failures)
    sections = (("Sweeps of plant options", "sweeps", sweep_pages(res)),
                ("Comparison tables", "table", tables_pages(res, tables)),
                ("Findings (generated from the metrics table)", "findings", findings_pages(res)),
                ("Why the paper's law is conservative: one step per sigma run", "gap",
                 gap_pages(res)),
                ("Appendix A: the study as run", "appendix", setup_pages(res)),
                ("Appendix B: robot models", "appendix", model_pages(res)),
                ("Appendix C: provenance", "appendix", iter([provenance_page(res)])))
    for title, section, figs in sections:
        first = True
        for fig in figs:
            if first:
                entry(title)
                first = False
            yield section, fig
            n += 1
