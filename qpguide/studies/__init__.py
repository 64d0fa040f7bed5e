"""Study files -> runs -> results on disk (``qpguide run``).

- :mod:`~qpguide.studies.schema`: the study file format, :func:`load_study`;
- :mod:`~qpguide.studies.expand`: the product of the axes, :class:`RunSpec`;
- :mod:`~qpguide.studies.execute`: one run, anywhere;
- :mod:`~qpguide.studies.runner`: serial, process pool or Dask;
- :mod:`~qpguide.studies.storage`: the results folder, atomic writes, resume;
- :mod:`~qpguide.studies.table`: the metrics table shared with the report;
- :mod:`~qpguide.studies.commands`: the ``run`` and ``report`` verbs.

Import the submodules directly; this package imports nothing itself, so
that the report can read the table format without loading the runner.
"""
