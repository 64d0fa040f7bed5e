"""Results on disk -> figures -> PDF (``qpguide report``).

Reporting reads only results folders (:mod:`~qpguide.reporting.results`), never a
controller or a simulator, so a report can be rebuilt anywhere from the files alone.
:func:`write_report` writes the whole PDF; :mod:`~qpguide.reporting.tables` holds the
tables (also printed by ``qpguide run``), :mod:`~qpguide.reporting.findings` the
sentences generated from the numbers and :mod:`~qpguide.reporting.pages` the page order.
"""

from qpguide.reporting.pdf import ReportInfo, write_report

__all__ = ["ReportInfo", "write_report"]
