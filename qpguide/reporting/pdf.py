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
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from qpguide.reporting.design_pages import is_design_folder, write_design_pdf
from qpguide.reporting.pages import report_pages
from qpguide.reporting.results import Results
from qpguide.reporting.style import RC
from qpguide.reporting.summary_pages import (
    contents_fit,
    contents_page_count,
    contents_pages,
    summary_pages,
)
from qpguide.util.atomic import atomic_write

__all__ = ["ReportInfo", "write_report"]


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


def _render(figures: Iterator[Figure] | Sequence[Figure], metadata: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    rc: Any = RC  # matplotlib types rcParams keys as literals
    with matplotlib.rc_context(rc), PdfPages(buf, metadata=metadata) as pages:
        for fig in figures:
            pages.savefig(fig)
    return buf.getvalue()


def write_report(results: str | Path, pdf: str | Path) -> ReportInfo:
    """Write the report of the results folder ``results`` to ``pdf`` (atomically).

    The body pages (:func:`~qpguide.reporting.pages.report_pages`) are drawn
    first, so that the summary and the contents in front of them can give
    their page numbers; the PDF outline (bookmarks) holds the same entries.

    Parameters
    ----------
    results : str or Path
        Folder written by ``qpguide run``, or by ``qpguide tune`` (then the
        design report, :mod:`~qpguide.reporting.design_pages`).
    pdf : str or Path
        Output file; its folder is created.
    """
    from pypdf import PdfReader, PdfWriter

    from qpguide.version import __version__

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
    toc: list[tuple[str, int]] = []
    sections: list[str] = []

    def body() -> Iterator[Figure]:
        for section, fig in report_pages(res, toc):
            sections.append(section)
            yield fig

    with matplotlib.rc_context(cast(Any, RC)):
        body_pdf = _render(body(), metadata)
        summary, free = summary_pages(res)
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
    writer.append(PdfReader(io.BytesIO(body_pdf)))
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
