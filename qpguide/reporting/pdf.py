"""The PDF report: every page of :mod:`qpguide.reporting.pages` into one reproducible file.

The same results folder gives the byte-identical PDF: the document dates are
those of the results (``environment.json``), fonts are embedded as TrueType
subsets, and nothing on a page depends on the time or the machine that
draws it.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import itertools
import os
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from qpguide.errors import OptionError
from qpguide.reporting import tables as tb
from qpguide.reporting.design_pages import is_design_folder, write_design_pdf
from qpguide.reporting.pages import PageTask, draw_task, page_tasks, task_entries
from qpguide.reporting.results import Results
from qpguide.reporting.style import RC
from qpguide.reporting.summary_pages import (
    contents_fit,
    contents_page_count,
    contents_pages,
    summary_pages,
)
from qpguide.util.atomic import atomic_write
from qpguide.util.workers import end_with_parent

__all__ = ["ReportInfo", "write_report", "share_tasks"]


@dataclass(frozen=True)
class ReportInfo:
    """What :func:`write_report` wrote: the file, its page count and the section of each page."""

    path: Path
    pages: int
    sections: list[str] = field(default_factory=list)


def _results_date(res: Results) -> datetime.datetime:
    text = str(res.environment.get("date", ""))
    try:
        d = datetime.datetime.strptime(text, "%Y-%m-%d %H:%M:%S UTC")
        return d.replace(tzinfo=datetime.UTC)
    except ValueError:
        return datetime.datetime(2000, 1, 1, tzinfo=datetime.UTC)


def _pdf_date(d: datetime.datetime) -> str:
    return d.strftime("D:%Y%m%d%H%M%SZ")


def _compact_images(pages: PdfPages) -> None:
    """Keep only the pixels of the images drawn so far, not the buffers they were cut from.

    A rasterised axes' image (:func:`~qpguide.reporting.style.raster`) is a view into a
    buffer of the whole page, which the PDF file would hold until closed (gigabytes over
    a hundred pages). Relies on the PDF backend's ``_images`` table (keyed by identity).
    """
    images = getattr(getattr(pages, "_file", None), "_images", None)
    if not isinstance(images, dict):
        return
    compact = {}
    for image, name, ob in images.values():
        if isinstance(image, np.ndarray) and image.base is not None:
            image = image.copy()
        compact[id(image)] = (image, name, ob)
    images.clear()
    images.update(compact)


def _render(figures: Iterator[Figure] | Sequence[Figure], metadata: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    rc: Any = RC  # matplotlib types rcParams keys as literals
    with matplotlib.rc_context(rc), PdfPages(buf, metadata=metadata) as pages:
        for fig in figures:
            pages.savefig(fig)
            _compact_images(pages)
    return buf.getvalue()


_WORKER_RESULTS: Results | None = None
"""The results folder of a report worker process (:func:`_init_worker`)."""

_COST = {"robot": 1.0, "paths": 3.0, "phase": 2.0, "wheels": 1.5, "weights": 1.5,
         "random": 3.0, "tables": 6.0, "models": 4.0, "findings": 2.5, "gap": 1.0,
         "setup": 1.0, "provenance": 0.2, "sweeps": 1.0}
"""Drawing time of a task, relative (a page of panels of a few runs is about 1.5)."""
_SCENARIO = ("paths", "phase", "wheels", "weights")
"""Tasks that draw the runs of one scenario."""


def _init_worker(res: Results, parent: int) -> None:
    global _WORKER_RESULTS
    end_with_parent(parent)
    _WORKER_RESULTS = res


def _draw_tasks(res: Results, tasks: Sequence[PageTask], metadata: dict[str, Any],
                then: Callable[[list[int]], Iterator[Figure]] | None = None
                ) -> tuple[bytes, list[int]]:
    """The pages of ``tasks`` in the order given, then those ``then`` draws from their page
    counts, as one PDF, and the page count of each task; a scenario's runs are read once."""
    counts = [0] * len(tasks)

    def figures() -> Iterator[Figure]:
        for i, task in enumerate(tasks):
            keep = task.kind in _SCENARIO and [t.key for t in tasks[i + 1:i + 2]] == [task.key]
            for fig in draw_task(res, task, keep):
                counts[i] += 1
                yield fig
        if then is not None:
            yield from then(counts)

    return _render(figures(), metadata), counts


def _worker_tasks(tasks: Sequence[PageTask], metadata: dict[str, Any]) -> tuple[bytes, list[int]]:
    assert _WORKER_RESULTS is not None, "a report worker started without its results folder"
    return _draw_tasks(_WORKER_RESULTS, tasks, metadata)


def _cost(task: PageTask, runs: Counter[tuple[str, str, str, str]]) -> float:
    scale = 1.0 + runs.get(task.key, 0) / 16.0 if task.kind in _SCENARIO else 1.0
    return _COST.get(task.kind, 1.0) * scale


def share_tasks(costs: Sequence[float], jobs: int) -> list[list[int]]:
    """The task indices each of ``jobs`` processes draws, from the tasks' relative ``costs``.

    The longest task first goes to the process with the least work so far (ties: the
    lower process, the earlier task), so that the processes end within about one task
    of each other; each list is in page order. The same costs give the same shares, so
    that the same folder and ``jobs`` give the same file.
    """
    load = [0.0] * jobs
    shares: list[list[int]] = [[] for _ in range(jobs)]
    for i in sorted(range(len(costs)), key=lambda i: (-costs[i], i)):
        w = min(range(jobs), key=lambda w: (load[w], w))
        shares[w].append(i)
        load[w] += costs[i]
    return [sorted(s) for s in shares if s]


def _pool(res: Results, jobs: int) -> Any:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # "spawn", as the study runner: workers start clean. They receive the verified
    # Results (records and metrics table, no time series), so none verifies the folder again.
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker, initargs=(res, os.getpid()))


def write_report(results: str | Path, pdf: str | Path, jobs: int = 1) -> ReportInfo:
    """Write the report of the results folder ``results`` to ``pdf`` (atomically).

    The body pages (:func:`~qpguide.reporting.pages.page_tasks`) are drawn
    first, so that the summary and the contents in front of them can give
    their page numbers; the PDF outline (bookmarks) holds the same entries.
    With ``jobs > 1`` the tasks (a scenario's together) are shared among this
    process and ``jobs - 1`` workers (:func:`share_tasks`), each drawing its
    share into a PDF of its own, this one then the summary and the contents,
    and the pages are put together in task order: the same pages and text as
    with ``jobs = 1``, and, for the same ``jobs``, the same bytes (each share
    embeds its own font subsets, so the bytes differ between values of ``jobs``).

    Parameters
    ----------
    results : str or Path
        Folder written by ``qpguide run``, or by ``qpguide tune`` (then the
        design report, :mod:`~qpguide.reporting.design_pages`, drawn in this
        process whatever ``jobs``).
    pdf : str or Path
        Output file; its folder is created.
    jobs : int
        Processes that draw the body pages (1: this process, one page after
        another). Above 1 the workers are started by "spawn", as those of the
        study runner: a script that calls this needs the
        ``if __name__ == "__main__":`` guard.

    Raises
    ------
    OptionError
        ``jobs`` below 1.
    """
    from pypdf import PdfReader, PdfWriter

    from qpguide.version import __version__

    if jobs < 1:
        raise OptionError(f"--jobs: must be 1 or more, got {jobs}")
    if is_design_folder(results):  # a folder of 'qpguide tune': the design report
        n, design_sections = write_design_pdf(results, pdf)
        return ReportInfo(Path(pdf), n, design_sections)
    res = Results(results)
    date = _results_date(res)
    metadata = {
        "Title": f"qpguide study report: {res.name}",
        "Author": "qpguide",
        "Subject": str(res.study.get("description", ""))[:200],
        "Creator": f"qpguide {__version__}",
        "Producer": f"matplotlib {matplotlib.__version__}, pypdf",
        "CreationDate": date,
        "ModDate": date,
    }
    tasks = page_tasks(res)
    runs = Counter(tb.scenario_of(r) for r in res.rows)
    # a scenario's tasks stay together, so that one process reads its runs, once
    units = [list(unit) for _, unit in itertools.groupby(
        range(len(tasks)), lambda i: tasks[i].key if tasks[i].kind in _SCENARIO else -i)]
    shares = [[i for u in share for i in units[u]] for share in share_tasks(
        [sum(_cost(tasks[i], runs) for i in unit) for unit in units], jobs)] or [[]]
    entries: list[tuple[str, int]] = []
    sections: list[str] = []
    others: list[tuple[bytes, list[int]]] = []

    def front(counts: list[int]) -> Iterator[Figure]:
        """The summary, then the contents once every process has drawn, into this PDF."""
        summary, free = summary_pages(res)
        yield from summary[:-1]
        others.extend(f.result() for f in futures)
        count_of = dict(zip(itertools.chain(*shares),
                            itertools.chain(counts, *(c for _, c in others)), strict=True))
        toc: list[tuple[str, int]] = []
        for i, task in enumerate(tasks):
            toc += task_entries(task, len(sections), count_of[i])
            sections.extend([task.section] * count_of[i])
        n_entries = len(toc) + 2
        shared = len(summary) == 2 and contents_fit(n_entries, free)
        n_front = len(summary) + (0 if shared else contents_page_count(n_entries))
        entries.extend([("Summary", 0), ("Contents", len(summary) - (1 if shared else 0)),
                        *((title, n_front + index) for title, index in toc)])
        contents = contents_pages(res, entries, summary[-1] if shared else None, free)
        sections[:0] = ["summary"] * len(summary) + ["contents"] * len(contents)
        yield summary[-1]
        yield from contents

    with (_pool(res, len(shares) - 1) if len(shares) > 1 else contextlib.nullcontext()) as pool:
        futures = [pool.submit(_worker_tasks, [tasks[i] for i in share], metadata)
                   for share in shares[1:]] if pool is not None else []
        try:
            drawn = [_draw_tasks(res, [tasks[i] for i in shares[0]], metadata, front), *others]
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    writer = PdfWriter()
    body: list[list[Any]] = [[] for _ in tasks]
    front_pages: list[Any] = []  # after the body pages of this process' PDF
    for (data, counts), share in zip(drawn, shares, strict=True):
        pages = iter(PdfReader(io.BytesIO(data)).pages if data else ())
        for i, count in zip(share, counts, strict=True):
            body[i] = list(itertools.islice(pages, count))
        front_pages += pages
    for page in [*front_pages, *itertools.chain(*body)]:
        writer.add_page(page)
    for title, index in entries:
        writer.add_outline_item(title=title, page_number=index)
    writer.add_metadata({f"/{k}": (_pdf_date(v) if isinstance(v, datetime.datetime) else v)
                         for k, v in metadata.items()})
    out_buf = io.BytesIO()
    writer.write(out_buf)
    atomic_write(Path(pdf), out_buf.getvalue())
    return ReportInfo(Path(pdf), len(sections), sections)
