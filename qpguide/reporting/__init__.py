"""Results on disk -> figures -> PDF (``qpguide report``): reporting reads only results
folders, never a controller or a simulator, so a report can be rebuilt anywhere from the
files alone."""

from qpguide.reporting.pdf import ReportInfo, write_report

__all__ = ["ReportInfo", "write_report"]
