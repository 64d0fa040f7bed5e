"""Results on disk -> figures -> PDF (``qpguide report``).

Reporting reads only results folders (:mod:`~qpguide.reporting.results`):
no controller and no simulator is involved, so a report can be rebuilt
anywhere from the files alone.

- :func:`write_report`: the whole PDF;
- :mod:`~qpguide.reporting.tables`: the tables, also printed by ``qpguide run``;
- :mod:`~qpguide.reporting.findings`: sentences generated from the numbers;
- :mod:`~qpguide.reporting.pages`: the page order, built from
  :mod:`~qpguide.reporting.overview_pages` (title, robots),
  :mod:`~qpguide.reporting.scenario_pages` (paths, errors, wheel speeds,
  weights; random initial conditions) and :mod:`~qpguide.reporting.table_pages`;
- :mod:`~qpguide.reporting.timeseries`, :mod:`~qpguide.reporting.robot_figure`:
  the figures; :mod:`~qpguide.reporting.layout`, :mod:`~qpguide.reporting.style`:
  page furniture and fixed styles.
"""

from qpguide.reporting.pdf import ReportInfo, write_report

__all__ = ["ReportInfo", "write_report"]
