"""The PDF report: every page of :mod:`qpguide.reporting.pages` into one reproducible file.

The same results folder gives the byte-identical PDF: the document dates are
those of the results (``environment.json``), fonts are embedded as TrueType
subsets, and nothing on a page depends on the time or the machine that
draws it.
"""

from __future__ import annotations

import datetime
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_pdf import PdfPages

from qpguide.reporting.pages import report_pages
from qpguide.reporting.results import Results
from qpguide.reporting.style import RC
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


def write_report(results: str | Path, pdf: str | Path) -> ReportInfo:
    """Write the report of the results folder ``results`` to ``pdf`` (atomically).

    Parameters
    ----------
    results : str or Path
        Folder written by ``qpguide run``.
    pdf : str or Path
        Output file; its folder is created.
    """
    res = Results(results)
    from qpguide.version import __version__

    date = _results_date(res)
    metadata = {
        "Title": f"qpguide study report: {res.name}",
        "Author": "qpguide",
        "Subject": str(res.study.get("description", ""))[:200],
        "Creator": f"qpguide {__version__}",
        "Producer": f"matplotlib {matplotlib.__version__}",
        "CreationDate": date,
        "ModDate": date,
    }
    buf = io.BytesIO()
    sections: list[str] = []
    rc: Any = RC  # matplotlib types rcParams keys as literals
    with matplotlib.rc_context(rc), PdfPages(buf, metadata=metadata) as pages:
        for section, fig in report_pages(res):
            pages.savefig(fig)
            sections.append(section)
    out = Path(pdf)
    atomic_write(out, buf.getvalue())
    return ReportInfo(out, len(sections), sections)
