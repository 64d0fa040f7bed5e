"""The PDF report: every page of :mod:`qpguide.reporting.pages` into one reproducible file.

The same results folder gives the byte-identical PDF: the document dates are
those of the results (``environment.json``), fonts are embedded as TrueType
subsets, and nothing on a page depends on the time or the machine that
draws it.
"""

from __future__ import annotations

import datetime
import io
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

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

    The PDF file holds every image until it is closed; a rasterised axes'
    image (:func:`~qpguide.reporting.style.raster`) is a view into a buffer of
    the whole page, so without this a report would hold a page-sized buffer
    per rasterised axes (gigabytes over a study of a hundred pages). The
    images are keyed by identity, so the copies are keyed anew. Relies on the
    PDF backend's ``_images`` table; without it, this does nothing.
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


def _init_worker(res: Results) -> None:
    global _WORKER_RESULTS
    _WORKER_RESULTS = res


def _draw_tasks(res: Results, tasks: Sequence[PageTask], metadata: dict[str, Any]
                ) -> tuple[bytes, list[int]]:
    """The pages of ``tasks``, in the order given, as one PDF, and the page count of each."""
    counts = [0] * len(tasks)

    def figures() -> Iterator[Figure]:
        for i, task in enumerate(tasks):
            for fig in draw_task(res, task):
                counts[i] += 1
                yield fig

    with matplotlib.rc_context(cast(Any, RC)):
        data = _render(figures(), metadata)
    return data, counts


def _worker_tasks(tasks: Sequence[PageTask], metadata: dict[str, Any]
                  ) -> tuple[bytes, list[int]]:
    assert _WORKER_RESULTS is not None, "a report worker started without its results folder"
    return _draw_tasks(_WORKER_RESULTS, tasks, metadata)


def _cost(task: PageTask, runs: dict[tuple[str, str, str, str], int]) -> float:
    base = _COST.get(task.kind, 1.0)
    if task.kind in ("paths", "phase", "wheels", "weights"):
        return base * (1.0 + runs.get(task.key, 0) / 16.0)
    return base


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
                               initializer=_init_worker, initargs=(res,))


def write_report(results: str | Path, pdf: str | Path, jobs: int = 1) -> ReportInfo:
    """Write the report of the results folder ``results`` to ``pdf`` (atomically).

    The body pages (:func:`~qpguide.reporting.pages.page_tasks`) are drawn
    first, so that the summary and the contents in front of them can give
    their page numbers; the PDF outline (bookmarks) holds the same entries.
    With ``jobs > 1`` the tasks are shared among that many worker processes
    (:func:`share_tasks`), each drawing its share into a PDF of its own while
    this process draws the summary, and the pages are put together in task
    order: the same pages and text as with ``jobs = 1``, and, for the same
    ``jobs``, the same bytes (each share embeds its own font subsets, so the
    bytes differ between values of ``jobs``).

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
    runs: dict[tuple[str, str, str, str], int] = {}
    for r in res.rows:
        runs[tb.scenario_of(r)] = runs.get(tb.scenario_of(r), 0) + 1
    shares = share_tasks([_cost(t, runs) for t in tasks], jobs)
    if len(shares) < 2:
        drawn = [_draw_tasks(res, [tasks[i] for i in share], metadata) for share in shares]
        with matplotlib.rc_context(cast(Any, RC)):
            summary, free = summary_pages(res)
    else:
        with _pool(res, len(shares)) as pool:
            futures = [pool.submit(_worker_tasks, [tasks[i] for i in share], metadata)
                       for share in shares]
            try:
                with matplotlib.rc_context(cast(Any, RC)):
                    summary, free = summary_pages(res)
                drawn = [f.result() for f in futures]
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
    # where the pages of each task are: (PDF of its process, index of its first page there)
    where: dict[int, tuple[int, int]] = {}
    for k, (share, (_, counts)) in enumerate(zip(shares, drawn, strict=True)):
        start = 0
        for i, count in zip(share, counts, strict=True):
            where[i] = (k, start)
            start += count
    count_of = {i: c for share, (_, counts) in zip(shares, drawn, strict=True)
                for i, c in zip(share, counts, strict=True)}
    toc: list[tuple[str, int]] = []
    sections: list[str] = []
    for i, task in enumerate(tasks):
        toc += task_entries(task, len(sections), count_of[i])
        sections += [task.section] * count_of[i]
    with matplotlib.rc_context(cast(Any, RC)):
        n_entries = len(toc) + 2
        shared = len(summary) == 2 and contents_fit(n_entries, free)
        n_contents = 0 if shared else contents_page_count(n_entries)
        front_n = len(summary) + n_contents
        entries = [("Summary", 0), ("Contents", len(summary) - 1 if shared else len(summary)),
                   *((title, front_n + index) for title, index in toc)]
        contents = contents_pages(res, entries, summary[-1] if shared else None, free)
        front_pdf = _render([*summary, *contents], metadata)
    writer = PdfWriter()
    writer.append(PdfReader(io.BytesIO(front_pdf)))
    readers = [PdfReader(io.BytesIO(data)) if sum(counts) else None for data, counts in drawn]
    for i in range(len(tasks)):
        k, start = where[i]
        reader = readers[k]
        for j in range(start, start + count_of[i]):
            assert reader is not None
            writer.add_page(reader.pages[j])
    for title, index in entries:
        writer.add_outline_item(title=title, page_number=index)
    writer.add_metadata({f"/{k}": (_pdf_date(v) if isinstance(v, datetime.datetime) else v)
                         for k, v in metadata.items()})
    out_buf = io.BytesIO()
    writer.write(out_buf)
    out = Path(pdf)
    atomic_write(out, out_buf.getvalue())
    front = ["summary"] * len(summary) + ["contents"] * n_contents
    return ReportInfo(out, front_n + len(sections), front + sections)
