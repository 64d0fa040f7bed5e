"""The body of a study report drawn in one process, without a PDF: the pages the
figure tests inspect and the parallel report must match."""

from __future__ import annotations

from collections.abc import Iterator

from matplotlib.figure import Figure

from qpguide.reporting.pages import draw_task, page_tasks, task_entries
from qpguide.reporting.results import Results


def report_pages(res: Results, toc: list[tuple[str, int]] | None = None
                 ) -> Iterator[tuple[str, Figure]]:
    """``(section, figure)`` for every body page, in order; ``toc`` is filled with
    ``(entry title, index of its first page counted from 0 in the body)``."""
    entries = toc if toc is not None else []
    n = 0
    for task in page_tasks(res):
        first = n
        for fig in draw_task(res, task):
            yield task.section, fig
            n += 1
        entries += task_entries(task, first, n - first)
