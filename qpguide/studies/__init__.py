"""Study files -> runs -> results on disk (``qpguide run``).

:mod:`~qpguide.studies.schema` reads a study file (:func:`load_study`),
:mod:`~qpguide.studies.expand` lists its runs (:class:`RunSpec`),
:mod:`~qpguide.studies.execute` computes one run anywhere and
:mod:`~qpguide.studies.runner` runs them serially, on a process pool or on Dask, into a
results folder (:mod:`qpguide.results.folder`). Import the submodules directly.
"""
