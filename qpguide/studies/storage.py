"""The results folder: atomic writes, resume, the metrics table, provenance.

Layout::

    <results>/study.toml          the study file as run (verbatim)
    <results>/environment.json    provenance of the runs present (see below), versions, seed
    <results>/feasibility.json    eqs. (36)-(37) per robot and reference
    <results>/timing.json         wall time of the last invocation, jobs, executor
    <results>/models/<robot>.toml copies of the robot model files (for the report)
    <results>/runs/<id>.npz       time series of one run (compact format, below)
    <results>/runs/<id>.json      its record: description, fingerprint, status, metrics,
                                  provenance
    <results>/metrics.csv         one row per run (and metrics.parquet)

Every file is written to a temporary name in the same folder and moved into
place with :func:`os.replace`, so a killed study leaves whole files only. A
run's ``.json`` is written after its ``.npz`` and marks it finished; a
resumed study skips a run whose record exists with status ``"ok"`` and the
same fingerprint (changing the study or the robot file reruns it). Runs that
raised are recorded with their error and run again on resume.

Provenance
----------
Each run record has ``"provenance"``: the git revision (``git_revision``,
without ``+dirty``), ``dirty`` (uncommitted changes to the package, models,
studies or ``pyproject.toml``; ``None`` outside git), ``date`` (UTC) and the
package versions and machine of the invocation that computed the run. A
reused run keeps its record untouched. ``environment.json`` is written at
the end of every invocation from the records of the study's runs only
(:meth:`ResultsFolder.summarise`), so an invocation that reuses every run
writes it unchanged: ``git_revision`` (with ``+dirty``) when all runs share
one revision, else ``"mixed: ..."``; ``date`` the latest and ``first_date``
the earliest computation date; ``versions`` and ``machine`` those of the
latest computation; ``provenance`` the runs per revision and date range
and a sentence (``text``) such as "110 runs computed at a07be60 (clean) on
2026-12-15 11:13 UTC". Records written before per-run provenance existed
take it from the ``environment.json`` they were found with (kept as
``provenance.legacy``).

The time series (``runs/<id>.npz``)
-----------------------------------
``SimResult.to_npz(compact=True)`` (format 2): an ``.npz`` with two
entries, ``header_json`` (task names, fallbacks, meta and, under
``storage``, the codec, shape and place of every array) and ``payload``
(the arrays, each zlib-compressed separately). Read them with
:meth:`qpguide.SimResult.from_npz`, which also reads the plain format of
earlier versions (one float64 ``.npy`` entry per array). Per array:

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
  integer multiples of ``2**(ceil(log2 max|x|) - 24)`` rounded toward zero,
  i.e. float32's precision at the column's largest magnitude (error below
  ``2**-23 max|x|``; a stored value is never larger in magnitude than the
  computed one, so ``|qdot_cmd| <= qdot_max`` still holds); a column with
  NaN or infinity is stored as float32 instead.

Metrics are computed in the worker from the full-precision series and
stored in the run's ``.json``; the report reads them from ``metrics.csv``
and draws the series (none of it differences the reduced-precision arrays).
The montecarlo study (800 runs of 3001 samples) takes about 35 MB instead of
332 MB.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.results.table import (
    FEASIBILITY_COLUMNS,
    METRIC_FIELDS,
    TABLE_COLUMNS,
    arrow_schema,
    to_csv,
)
from qpguide.studies.execute import RunOutcome
from qpguide.studies.expand import RunSpec
from qpguide.studies.schema import RobotSpec
from qpguide.util.atomic import atomic_write

__all__ = ["ResultsFolder", "run_provenance", "summarise_provenance", "describe_provenance"]


def _json_bytes(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=False, default=list) + "\n").encode()


def run_provenance(environment: dict[str, Any]) -> dict[str, Any]:
    """What a run's record keeps of the environment of the invocation that computed it."""
    rev = str(environment.get("git_revision", "unknown"))
    dirty: bool | None = rev.endswith("+dirty")
    rev = rev.removesuffix("+dirty")
    if rev == "unknown":
        dirty = None
    return {"git_revision": rev, "dirty": dirty, "date": str(environment.get("date", "")),
            "versions": environment.get("versions", {}),
            "machine": environment.get("machine", {})}


def _legacy(previous: dict[str, Any] | None) -> dict[str, Any]:
    """The provenance of records without their own: that of an older ``environment.json``."""
    if previous is None:
        return run_provenance({})
    prov = previous.get("provenance")
    if isinstance(prov, dict) and isinstance(prov.get("legacy"), dict):
        return dict(prov["legacy"])
    return run_provenance(previous)


def _revision_text(rev: str, dirty: bool | None) -> str:
    if rev == "unknown" or not rev:
        return "an unknown revision (not a git checkout)"
    state = "uncommitted changes" if dirty else "clean"
    return f"{rev[:7]} ({state})"


def _date_text(first: str, last: str) -> str:
    a, b = first[:16], last[:16]  # minutes: "2026-12-15 11:13"
    if not a:
        return "an unknown date"
    if a == b:
        return f"{a} UTC"
    return f"{a} - {b} UTC" if a[:10] != b[:10] else f"{a} - {b[11:]} UTC"


def describe_provenance(groups: Sequence[dict[str, Any]], total: int) -> str:
    """One sentence: how many runs were computed at which revision, when.

    ``groups`` as in ``environment.json`` (``provenance.groups``): one per
    revision and dirty state, with ``runs``, ``first`` and ``last`` dates.
    """
    if not groups:
        return "no runs"
    parts = [f"{g['runs']} {'run' if g['runs'] == 1 else 'runs'} computed at "
             f"{_revision_text(g['git_revision'], g['dirty'])} on "
             f"{_date_text(g['first'], g['last'])}" for g in groups]
    if len(parts) == 1:
        return parts[0]
    return f"{total} runs: " + "; ".join(parts)


def summarise_provenance(stamps: Sequence[dict[str, Any]], seed: int | None,
                         legacy: dict[str, Any] | None = None) -> dict[str, Any]:
    """``environment.json`` from the provenance of each run present (module docstring)."""
    groups: dict[tuple[str, bool | None], dict[str, Any]] = {}
    for p in stamps:
        key = (str(p.get("git_revision", "unknown")), p.get("dirty"))
        date = str(p.get("date", ""))
        g = groups.setdefault(key, {"git_revision": key[0], "dirty": key[1], "runs": 0,
                                    "first": date, "last": date})
        g["runs"] += 1
        g["first"] = min(g["first"], date)
        g["last"] = max(g["last"], date)
    ordered = sorted(groups.values(), key=lambda g: (g["first"], g["git_revision"]))
    latest = max(stamps, key=lambda p: str(p.get("date", "")), default=run_provenance({}))

    def full(g: dict[str, Any]) -> str:
        return g["git_revision"] + ("+dirty" if g["dirty"] else "")

    if len(ordered) == 1:
        revision = full(ordered[0])
    elif ordered:
        revision = "mixed: " + ", ".join(f"{g['runs']} at {full(g)}" for g in ordered)
    else:
        revision = "unknown"
    prov: dict[str, Any] = {"runs": len(stamps), "groups": ordered,
                            "text": describe_provenance(ordered, len(stamps))}
    if legacy is not None:
        prov["legacy"] = legacy
    return {
        "versions": latest.get("versions", {}),
        "git_revision": revision,
        "dirty": any(bool(g["dirty"]) for g in ordered),
        "seed": seed,
        "date": max((g["last"] for g in ordered), default=""),
        "first_date": min((g["first"] for g in ordered), default=""),
        "machine": latest.get("machine", {}),
        "provenance": prov,
    }


class ResultsFolder:
    """Reader and writer of one results folder (see the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs = self.root / "runs"

    def run_file(self, run_id: str, suffix: str) -> Path:
        return self.runs / f"{run_id}{suffix}"

    def prepare(self, study_text: str, robots: Iterable[RobotSpec],
                feasibility: list[dict[str, Any]]) -> None:
        """Write the study file as run, robot copies and feasibility.

        ``environment.json`` is not touched here: it describes the runs
        present and is written at the end (:meth:`write_environment`).

        Each robot gets its model file as it is (``models/<name>.toml``), a copy
        of any other file it is read from (a user's MJCF, as
        ``models/<name>.<file name>``), and ``models/<name>.overrides.json``:
        the dotted keys that rebuild the study's robot from these copies (its
        overrides, and the MJCF pointed at the copy). The overrides are written
        first, so a copy never sits beside overrides of an older run.
        """
        self.runs.mkdir(parents=True, exist_ok=True)
        atomic_write(self.root / "study.toml", study_text.encode())
        atomic_write(self.root / "feasibility.json", _json_bytes(feasibility))
        models = self.root / "models"
        for rs in robots:
            overrides = dict(rs.overrides)
            for asset in rs.assets():
                copy = f"{rs.name}.{asset.name}"
                atomic_write(models / copy, asset.read_bytes())
                overrides["contact.mjcf"] = copy
            atomic_write(models / f"{rs.name}.overrides.json", _json_bytes(overrides))
            atomic_write(models / f"{rs.name}.toml", rs.path.read_bytes())

    def record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of a run, or ``None``."""
        p = self.run_file(run_id, ".json")
        if not p.exists():
            return None
        with open(p, encoding="utf-8") as f:
            rec: dict[str, Any] = json.load(f)
        return rec

    def finished(self, spec: RunSpec, fingerprint: str) -> bool:
        """Whether ``spec`` already ran successfully with this fingerprint."""
        rec = self.record(spec.run_id)
        return (rec is not None and rec.get("status") == "ok"
                and rec.get("fingerprint") == fingerprint
                and self.run_file(spec.run_id, ".npz").exists())

    def store(self, outcome: RunOutcome) -> None:
        """Write a run's time series (if any) and then its record, each atomically."""
        if outcome.npz is not None:
            atomic_write(self.run_file(outcome.run_id, ".npz"), outcome.npz)
        else:
            stale = self.run_file(outcome.run_id, ".npz")
            if stale.exists():
                stale.unlink()
        atomic_write(self.run_file(outcome.run_id, ".json"), _json_bytes(outcome.record))

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold an exclusive lock on the folder (one writer at a time; POSIX ``flock``).

        Raises
        ------
        StudyError
            Another process holds the lock.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock, as before
            yield
            return
        with open(self.root / ".lock", "w") as f:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise StudyError(f"{self.root}: another 'qpguide run' is writing to this "
                                 "results folder; wait for it, or use another -o folder"
                                 ) from None
            try:
                yield
            finally:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)

    def environment(self) -> dict[str, Any] | None:
        """The stored ``environment.json``, or ``None`` (none yet, or not readable)."""
        p = self.root / "environment.json"
        try:
            with open(p, encoding="utf-8") as f:
                env = json.load(f)
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            return None
        return env if isinstance(env, dict) else None

    def summarise(self, specs: Sequence[RunSpec], seed: int | None,
                  previous: dict[str, Any] | None) -> dict[str, Any]:
        """The ``environment.json`` of the runs of ``specs`` present (module docstring).

        Parameters
        ----------
        specs : sequence of RunSpec
            The study's runs; those without a record are left out.
        seed : int or None
            The study's seed.
        previous : dict, optional
            The ``environment.json`` found at the start of the invocation:
            the provenance of records that have none of their own.
        """
        legacy = _legacy(previous)
        stamps = []
        used_legacy = False
        for spec in specs:
            rec = self.record(spec.run_id)
            if rec is None:
                continue
            p = rec.get("provenance")
            if not isinstance(p, dict):
                p, used_legacy = legacy, True
            stamps.append(p)
        return summarise_provenance(stamps, seed, legacy if used_legacy else None)

    def write_environment(self, environment: dict[str, Any]) -> None:
        atomic_write(self.root / "environment.json", _json_bytes(environment))

    def write_timing(self, timing: dict[str, Any]) -> None:
        atomic_write(self.root / "timing.json", _json_bytes(timing))

    def table_rows(self, specs: Sequence[RunSpec], feasibility: list[dict[str, Any]]
                   ) -> list[dict[str, Any]]:
        """One row per run of ``specs`` (in order), from the stored records."""
        feas = {(f["robot"], f["reference"]): f for f in feasibility}
        rows = []
        for spec in specs:
            rec = self.record(spec.run_id)
            if rec is None:
                continue
            f = feas.get((spec.robot, spec.reference.name), {})
            row: dict[str, Any] = {"run_id": spec.run_id, **spec.axes,
                                   "status": rec["status"], "error": rec["error"]}
            row.update({k: rec["metrics"].get(k, math.nan) for k in METRIC_FIELDS})
            row.update({k: f.get(k, math.nan) for k in FEASIBILITY_COLUMNS})
            row["wall_time"] = rec["wall_time"]
            row["n_warnings"] = len(rec.get("warnings", []))
            rows.append(row)
        return rows

    def write_table(self, rows: list[dict[str, Any]]) -> list[str]:
        """Write ``metrics.csv`` and ``metrics.parquet``; returns the files written."""
        atomic_write(self.root / "metrics.csv", to_csv(rows).encode())
        written = ["metrics.csv"]
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return written
        table = pa.Table.from_pylist([{k: r[k] for k in TABLE_COLUMNS} for r in rows],
                                     schema=arrow_schema(pa))
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        atomic_write(self.root / "metrics.parquet", sink.getvalue().to_pybytes())
        written.append("metrics.parquet")
        return written

