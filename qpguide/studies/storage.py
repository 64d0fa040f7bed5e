"""The results folder of a study: where it is written and read, and what its series keep.

The folder has one owner, :class:`qpguide.results.folder.ResultsFolder`
(its layout, atomic writes, resume, verification and the refusal of
other formats are documented there), used by the runner
(:mod:`qpguide.studies.runner`) and the report
(:class:`qpguide.reporting.results.Results`); its provenance is
:mod:`qpguide.results.provenance`. This module names them for the studies
package.

What a run keeps of its time series is the study's ``[storage] series``:
``"full"`` (default) every series as below; ``"decimated"`` the run at every
``m``-th guidance instant, at most 301 of them
(:meth:`~qpguide.sim.result.SimResult.decimated`), enough for the report's
plots; ``"none"`` no ``.npz`` at all (the record says ``"series": "none"``).
Metrics are always computed from the full run.

The time series (``runs/<id>.npz``)
-----------------------------------
``SimResult.to_npz(compact=True)`` (format 2): an ``.npz`` with two
entries, ``header_json`` (task names, fallbacks, meta and, under
``storage``, the codec, shape and place of every array) and ``payload``
(the arrays, each zlib-compressed separately). Read them with
:meth:`qpguide.SimResult.from_npz`. Per array:

- ``t``: not stored when it is bit-identical to ``arange(K + 1) * dt``
  (``dt`` of the meta; recomputed on load), else as ``e_r``;
- ``e_r``, ``e_phi``: float64, bit-exact (third differences of the bit
  patterns, lossless): the metrics and the report's error plots and
  envelopes threshold them, and metrics recomputed from the file equal the
  stored ones;
- ``qdot_max`` (float64), ``saturated`` (bool): as they are;
- ``weights``, ``capacities``: float32 (relative error <= 2**-24), kept in
  float64 instead if float32 would change which values are zero, their
  signs or their NaNs (the report masks ``weight == 0 & capacity > 0``);
- ``solve_time``: integer nanoseconds (the clock's resolution; error <= 0.5 ns);
- ``pose``, ``ref_r``, ``ref_rdot``, ``ref_phi``, ``ref_phidot``,
  ``qdot_cmd``, ``qdot``, ``twist`` and every plant signal: per column,
  integer multiples of ``2**(floor(log2 max|x|) + 1 - 24)`` rounded toward zero,
  i.e. float32's precision at the column's largest magnitude (error below
  ``2**-23 max|x|``; a stored value is never larger in magnitude than the
  computed one, so ``|qdot_cmd| <= qdot_max`` still holds); a column with
  NaN or infinity is stored as float32 instead.

Metrics are computed in the worker from the full-precision series and
stored in the run's ``.json``; the report reads them from ``metrics.csv``
and draws the series (none of it differences the reduced-precision arrays).
The montecarlo study (800 runs of 3001 samples) took about 35 MB instead of
332 MB in this format; it now keeps decimated series (1000 runs, about 17 MB).
"""

from __future__ import annotations

from qpguide.results.folder import ModelCopy, ResultsFolder
from qpguide.results.integrity import SERIES_CHECKSUM, record_problem, series_problem
from qpguide.results.provenance import (
    describe_provenance,
    run_provenance,
    summarise_provenance,
)

__all__ = ["ResultsFolder", "ModelCopy", "run_provenance", "summarise_provenance",
           "describe_provenance", "record_problem", "series_problem", "SERIES_CHECKSUM"]
