"""The results folder of a study for the studies package, and what its series keep.

The folder's one owner is :class:`qpguide.results.folder.ResultsFolder` (layout,
atomic writes, resume, verification); its provenance is :mod:`qpguide.results.provenance`.

What a run keeps of its time series is the study's ``[storage] series``: ``"full"``
(default) every series; ``"decimated"`` at most 301 guidance instants
(:meth:`~qpguide.sim.result.SimResult.decimated`); ``"none"`` no ``.npz``. Metrics
are always computed from the full run, in the worker.

The time series (``runs/<id>.npz``) is ``SimResult.to_npz(compact=True)``: entries
``header_json`` (names, meta and the codec, shape and place of every array) and
``payload`` (each array zlib-compressed). Per array:

- ``t``: not stored when it is ``arange(K + 1) * dt``, else as ``e_r``;
- ``e_r``, ``e_phi``: float64, bit-exact (third differences of the bit patterns), so
  metrics recomputed from the file equal the stored ones;
- ``qdot_max``, ``saturated``: as they are;
- ``weights``, ``capacities``: float32, or float64 where float32 would change a
  zero, a sign or a NaN;
- ``solve_time``: integer nanoseconds;
- every other column (poses, references, wheel speeds, plant signals): integer
  multiples of ``2**(floor(log2 max|x|) + 1 - 24)`` rounded toward zero, float32's
  precision at the column's largest magnitude (so ``|qdot_cmd| <= qdot_max`` still
  holds); a column with NaN or infinity as float32.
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
