"""Study files -> runs -> results on disk (``qpguide run``).

- :mod:`~qpguide.studies.schema`: the study file format, :func:`load_study`;
- :mod:`~qpguide.studies.expand`: the product of the axes, :class:`RunSpec`;
- :mod:`~qpguide.studies.execute`: one run, anywhere;
- :mod:`~qpguide.studies.runner`: serial, process pool or Dask;
- :mod:`qpguide.results.folder`: the results folder, atomic writes, resume.

The metrics table format (:mod:`qpguide.results.table`) is shared with the
report; the ``run`` verb is in :mod:`qpguide.cli`.

Import the submodules directly; this package imports nothing itself.
"""
