"""The results folder: atomic writes, resume, the metrics table.

Layout::

    <results>/study.toml          the study file as run (verbatim)
    <results>/environment.json    versions, git revision, seed, date, machine
    <results>/feasibility.json    eqs. (36)-(37) per robot and reference
    <results>/timing.json         wall time of the last invocation, jobs, executor
    <results>/models/<robot>.toml copies of the robot model files (for the report)
    <results>/runs/<id>.npz       time series of one run (SimResult.to_npz)
    <results>/runs/<id>.json      its record: description, fingerprint, status, metrics
    <results>/metrics.csv         one row per run (and metrics.parquet)

Every file is written to a temporary name in the same folder and moved into
place with :func:`os.replace`, so a killed study leaves whole files only. A
run's ``.json`` is written after its ``.npz`` and marks it finished; a
resumed study skips a run whose record exists with status ``"ok"`` and the
same fingerprint (changing the study or the robot file reruns it). Runs that
raised are recorded with their error and run again on resume.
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

__all__ = ["ResultsFolder"]


def _json_bytes(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=False, default=list) + "\n").encode()


class ResultsFolder:
    """Reader and writer of one results folder (see the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs = self.root / "runs"

    def run_file(self, run_id: str, suffix: str) -> Path:
        return self.runs / f"{run_id}{suffix}"

    def prepare(self, study_text: str, robots: Iterable[RobotSpec], environment: dict[str, Any],
                feasibility: list[dict[str, Any]]) -> None:
        """Write the study file as run, the environment, robot copies and feasibility.

        Each robot gets its model file as it is (``models/<name>.toml``), a copy
        of any other file it is read from (a user's MJCF, as
        ``models/<name>.<file name>``), and ``models/<name>.overrides.json``:
        the dotted keys that rebuild the study's robot from these copies (its
        overrides, and the MJCF pointed at the copy). The overrides are written
        first, so a copy never sits beside overrides of an older run.
        """
        self.runs.mkdir(parents=True, exist_ok=True)
        atomic_write(self.root / "study.toml", study_text.encode())
        atomic_write(self.root / "environment.json", _json_bytes(environment))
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

