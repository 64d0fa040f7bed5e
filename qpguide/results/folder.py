"""The results folder of a study: its one writer and reader, :class:`ResultsFolder`.

Layout::

    <results>/study.toml          the study file as run (verbatim)
    <results>/environment.json    provenance of the runs present, versions, seed, format
                                  (:mod:`qpguide.results.provenance`)
    <results>/feasibility.json    eqs. (36)-(37) per robot and reference
    <results>/timing.json         the invocations that computed the runs: command,
                                  revision, machine, runs executed, wall time
    <results>/models/<robot>.toml copies of the robot model files (for the report), with
                                  <robot>.overrides.json and any other file it is read from
    <results>/runs/<id>.npz       time series of one run (compact format,
                                  :meth:`qpguide.SimResult.to_npz`)
    <results>/runs/<id>.json      its record: description, fingerprint, status, metrics,
                                  provenance, format, checksum of the ``.npz``
    <results>/runs/batch-<h>.json the records of one batch of runs, together
                                  (:mod:`qpguide.results.packs`)
    <results>/metrics.csv         one row per run (and metrics.parquet)
    <results>/tables/<name>.csv   long tables of the report, which its PDF summarises
                                  (:meth:`ResultsFolder.write_report_table`)
    <results>/.lock               held by the one writer (:meth:`ResultsFolder.lock`)

The runner writes the folder and the report reads it through this class only. Every
file is written atomically, and not at all when its bytes would not change; a run's
record is written after its ``.npz`` and marks it finished. Checks, damage and other
formats: ``docs/guide/results-folders.md``; a folder from someone else:
``docs/guide/trust.md``.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import secrets
import stat
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from qpguide.errors import StudyError
from qpguide.results.integrity import (
    MAX_SERIES_BYTES,
    RECORD_CHECKSUM,
    RECORD_FORMAT,
    SERIES_CHECKSUM,
    OtherFormatError,
    format_problem,
    record_checksum,
    record_problem,
    series_bytes_problem,
)
from qpguide.results.packs import index_packs, pack_bytes, pack_name, read_pack
from qpguide.results.provenance import summarise_provenance
from qpguide.results.table import (
    FEASIBILITY_COLUMNS,
    METRIC_FIELDS,
    TABLE_COLUMNS,
    arrow_schema,
    parse_csv,
    to_csv,
)
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult
from qpguide.util.atomic import atomic_write, remove_partial_writes, update_file
from qpguide.util.safe_io import NAME_MAX, check_name, check_no_link, read_bytes

__all__ = ["ResultsFolder", "ModelCopy", "Outcome", "REQUIRED_FILES", "MAX_FILE_BYTES",
           "PATH_MAX", "TABLE_CHECKSUM"]

MAX_FILE_BYTES = 1 << 30
"""Most bytes a file of the folder other than a series may have to be read."""

PATH_MAX = 4096
"""Longest path the usual systems open (Linux's ``PATH_MAX``)."""

TABLE_CHECKSUM = "metrics_sha256"
"""Key of ``environment.json`` holding the SHA-256 (hex) of ``metrics.csv``."""

_TMP_SUFFIX = len(".99999999.0123abcd.tmp") + 1
"""Characters an atomic write's temporary name adds to a file name (a dot in front)."""

REQUIRED_FILES = ("study.toml", "environment.json", "feasibility.json", "metrics.csv")
"""The files of a finished results folder (``timing.json`` is written last of all)."""


def _json_bytes(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=False, default=list) + "\n").encode()


@dataclass(frozen=True)
class ModelCopy:
    """A robot as the folder keeps it: label, model file, dotted-key overrides, and the
    other files it is read from (a user's MJCF)."""

    name: str
    path: Path
    overrides: Mapping[str, Any]
    assets: tuple[Path, ...] = ()


class Outcome(Protocol):
    """A computed run (:class:`qpguide.studies.execute.RunOutcome`)."""

    run_id: str
    record: dict[str, Any]
    npz: bytes | None


def _toml(data: bytes) -> dict[str, Any]:
    return tomllib.loads(data.decode())


class ResultsFolder:
    """The one writer and reader of a study's results folder.

    Parameters
    ----------
    root : str or Path
    rebuild : bool
        Every run is computed again (``--fresh``): packs of another format are
        removed instead of refused.
    """

    def __init__(self, root: str | Path, *, rebuild: bool = False) -> None:
        self.root = Path(root)
        self.runs = self.root / "runs"
        self.models = self.root / "models"
        self.rebuild = rebuild
        self._packed: dict[str, tuple[Any, Path]] | None = None
        self._holders: dict[str, set[Path]] = {}
        self._records: dict[str, dict[str, Any]] = {}
        self._damaged: list[tuple[Path, str]] = []
        self._table_digest: str | None = None

    def run_file(self, run_id: str, suffix: str) -> Path:
        """``runs/<run_id><suffix>``; a :class:`StudyError` if ``run_id`` is not one file name."""
        check_name(run_id, "run id", self.root / "metrics.csv")
        return self.runs / f"{run_id}{suffix}"

    def check_names(self, run_ids: Iterable[str], robots: Iterable[str]) -> None:
        """Refuse, before any run, a run's or robot's file whose temporary name would
        exceed :data:`~qpguide.util.safe_io.NAME_MAX` bytes or its path :data:`PATH_MAX`."""
        root = self.root.resolve()
        for names, folder, suffix, what in ((run_ids, "runs", ".json", "run id"),
                                            (robots, "models", ".overrides.json", "robot")):
            for name in names:
                check_name(name, what, self.root)
                length = len(f"{name}{suffix}".encode()) + _TMP_SUFFIX
                if length > NAME_MAX:
                    raise StudyError(
                        f"{self.root}: the {what} {name[:60]!r}... makes file names of "
                        f"{length} bytes, over the file-system limit of {NAME_MAX}; give "
                        "its robot, reference, initial condition, plant or controller a "
                        "shorter name (a run id joins them with dots)")
                path = root / folder / ("." + name + suffix + "x" * (_TMP_SUFFIX - 1))
                if len(str(path).encode()) >= PATH_MAX:
                    raise StudyError(
                        f"{self.root}: the path of the {what} {name[:60]!r}... in this "
                        f"folder is {len(str(path).encode())} bytes, over the system's "
                        f"limit of {PATH_MAX}; choose a results folder with a shorter path "
                        "(-o) or give the runs shorter names")

    def check_links(self) -> None:
        """Refuse a symbolic link at ``runs/``, ``models/`` or ``.lock``."""
        for p, what in ((self.runs, "runs/ folder"), (self.models, "models/ folder"),
                        (self.root / ".lock", "lock file")):
            check_no_link(p, self.root, what)

    def refuse_format(self, path: Path, problem: str) -> StudyError:
        """The error refusing a file of another format, naming the file and the rebuild."""
        design = self.root.parent
        if self.root.name == "evaluations" and (design / "design.json").is_file():
            command, what = f"qpguide tune STUDY --fresh -o {design}", "design"
        else:
            command, what = f"qpguide run STUDY --fresh -o {self.root}", "results"
        return StudyError(f"{path}: {problem}; this qpguide reads no results of another "
                          f"format: rebuild the folder with `{command}` (STUDY: the study "
                          f"file of these {what})")

    def refuse_damage(self, path: Path, problem: str) -> StudyError:
        """The error refusing a damaged file, naming it and the fix."""
        return StudyError(f"{path}: {problem}; rerun `qpguide run STUDY -o {self.root}` (STUDY: "
                          "the study file of these results) to recompute it")

    # -- writing ---------------------------------------------------------------------------

    def check_writable(self) -> None:
        """Make the folder and ``runs/`` and write a probe file in each; a
        :class:`StudyError` naming the path if that fails."""
        fix = "choose another -o folder"
        self.check_links()
        for d, what in ((self.root, "the results folder"), (self.runs, "its runs/ folder")):
            if d.exists() and not d.is_dir():
                raise StudyError(f"{d}: a file is in the way of {what}; move it away or "
                                 f"{fix}")
            try:
                d.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StudyError(f"{exc.filename or d}: cannot create {what} "
                                 f"({exc.strerror or exc}); {fix}") from None
        for d in (self.root, self.runs):
            probe = d / f".probe.{os.getpid()}.{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                try:
                    with os.fdopen(fd, "wb") as f:
                        f.write(b"\0" * 4096)
                        f.flush()
                        os.fsync(f.fileno())
                finally:
                    probe.unlink(missing_ok=True)
            except OSError as exc:
                raise StudyError(f"{d}: cannot write to this folder ({exc.strerror or exc}); "
                                 f"make it writable, free some space, or {fix}") from None

    def remove_partial_writes(self) -> list[Path]:
        """Remove (and return) the temporary files of interrupted atomic writes."""
        return [p for d in (self.root, self.runs, self.models) for p in remove_partial_writes(d)]

    @contextlib.contextmanager
    def writing(self, what: str) -> Iterator[None]:
        """Turn an ``OSError`` while writing into a :class:`StudyError` naming the file."""
        try:
            yield
        except StudyError:
            raise
        except OSError as exc:
            path = exc.filename or self.root
            raise StudyError(f"{path}: cannot write {what} ({exc.strerror or exc}); the "
                             "finished runs are stored: free some space or make the folder "
                             "writable, then rerun the same command to resume") from None

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold an exclusive ``flock`` on the folder (one writer at a time); a
        :class:`StudyError` if another process holds it or the folder cannot be written."""
        self.check_writable()
        with self._flock(os.O_WRONLY | os.O_CREAT, False,
                         "another 'qpguide run' or 'qpguide tune' is writing to this results "
                         "folder, or a 'qpguide report' is reading it; wait for it, or use "
                         "another -o folder"):
            yield

    @contextlib.contextmanager
    def _flock(self, flags: int, shared: bool, busy: str) -> Iterator[None]:
        """Hold a shared or exclusive ``flock`` on ``.lock`` (none where there is no
        ``fcntl``); a :class:`StudyError` saying ``busy``."""
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            yield
            return
        fd = self._open_lock(flags)
        try:
            try:
                operation = fcntl.LOCK_SH if shared else fcntl.LOCK_EX
                fcntl.flock(fd, operation | fcntl.LOCK_NB)
            except OSError:
                raise StudyError(f"{self.root}: {busy}") from None
            try:
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def _open_lock(self, flags: int) -> int:
        """The descriptor of ``.lock``, never opened through a link nor truncated."""
        path = self.root / ".lock"
        check_no_link(path, self.root, "lock file")
        try:
            fd = os.open(path, flags | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0),
                         0o666)
        except OSError as exc:
            check_no_link(path, self.root, "lock file")
            raise StudyError(f"{path}: cannot open the lock file ({exc.strerror or exc}); "
                             "choose another -o folder") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise StudyError(f"{path}: the lock file is not a regular file; remove it")
        return fd

    @contextlib.contextmanager
    def reading(self) -> Iterator[None]:
        """Hold a shared lock while reading (the report); a read-only folder without
        ``.lock`` is read unlocked.

        Raises
        ------
        StudyError
            A writer holds the lock, or ``.lock`` is a symbolic link or special file.
        """
        if not self.root.is_dir():
            yield  # refused by require_complete, naming the folder
            return
        flags = os.O_RDONLY
        if not os.path.lexists(self.root / ".lock"):
            if not os.access(self.root, os.W_OK):
                yield
                return
            flags |= os.O_CREAT
        with self._flock(flags, True, "a 'qpguide run' or 'qpguide tune' is "
                         "writing to this results folder; wait for it to finish, then make "
                         "the report"):
            yield

    def prepare(self, study_text: str, models: Iterable[ModelCopy],
                feasibility: list[dict[str, Any]]) -> None:
        """Write the study file, feasibility and robot copies: ``models/<name>.toml``,
        ``models/<name>.<file name>`` for each asset, and ``models/<name>.overrides.json``
        (written first, so a copy never sits beside overrides of an older run)."""
        self.check_writable()
        self.remove_partial_writes()
        with self.writing("the study's files"):
            update_file(self.root / "study.toml", study_text.encode())
            update_file(self.root / "feasibility.json", _json_bytes(feasibility))
            if self.models.exists() and not self.models.is_dir():
                raise StudyError(f"{self.models}: a file is in the way of the models/ folder; "
                                 "move it away or choose another -o folder")
            for m in models:
                overrides = dict(m.overrides)
                for asset in m.assets:
                    copy = f"{m.name}.{asset.name}"
                    update_file(self.models / copy, asset.read_bytes())
                    overrides["contact.mjcf"] = copy
                update_file(self.models / f"{m.name}.overrides.json", _json_bytes(overrides))
                update_file(self.models / f"{m.name}.toml", m.path.read_bytes())

    def _stamp(self, outcome: Outcome) -> None:
        """Give the record its format and the checksum of its series; write the series."""
        outcome.record["format"] = RECORD_FORMAT
        path = self.run_file(outcome.run_id, ".npz")
        # the old record goes first: a kill before the new one is written leaves a run
        # without a record (computed again, silently), not a record beside another series
        self.run_file(outcome.run_id, ".json").unlink(missing_ok=True)
        if outcome.npz is not None:
            outcome.record[SERIES_CHECKSUM] = hashlib.sha256(outcome.npz).hexdigest()
            atomic_write(path, outcome.npz)
        else:
            outcome.record.pop(SERIES_CHECKSUM, None)
            path.unlink(missing_ok=True)
        outcome.record[RECORD_CHECKSUM] = record_checksum(outcome.record)
        self._records.pop(outcome.run_id, None)

    def store(self, outcome: Outcome) -> None:
        """Write a run's time series (if any), then its record; a :class:`StudyError`
        if a file cannot be written."""
        with self.writing(f"run {outcome.run_id}"):
            self._unpack({outcome.run_id})
            self._stamp(outcome)
            atomic_write(self.run_file(outcome.run_id, ".json"), _json_bytes(outcome.record))

    def store_batch(self, outcomes: Sequence[Outcome]) -> None:
        """:meth:`store` for a batch: the records go into one pack
        (:mod:`qpguide.results.packs`) and are removed from anywhere else."""
        if len(outcomes) == 1:
            self.store(outcomes[0])
            return
        ids = [o.run_id for o in outcomes]
        self._packs()  # where these runs are stored now, read before anything is written
        with self.writing(f"the batch of runs {ids[0]} ... ({len(ids)} runs)"):
            path = self.runs / pack_name(ids)
            self._unpack(set(ids))  # as in _stamp: no old record outlives its series
            for o in outcomes:
                self._stamp(o)
            atomic_write(path, pack_bytes({o.run_id: o.record for o in outcomes}))
            packed = self._packs()
            for o in outcomes:
                packed[o.run_id] = (o.record, path)
                self._holders[o.run_id] = {path}

    def _packs(self) -> dict[str, tuple[Any, Path]]:
        """Run id -> (record, pack file), read once; a pack of another format is refused
        (with :attr:`rebuild`: removed)."""
        if self._packed is None:
            index = index_packs(self.runs)
            for path, problem in index.other_format:
                if not self.rebuild:
                    raise self.refuse_format(path, problem)
                path.unlink(missing_ok=True)
            self._packed, self._holders = index.records, index.holders
            self._damaged = index.damaged
        return self._packed

    def damaged_packs(self) -> list[str]:
        """Move each unreadable pack aside (``<name>.damaged``); one warning text each."""
        self._packs()
        problems = []
        for path, problem in self._damaged:
            problems.append(f"{path}: the pack of run records {problem}; its runs are "
                            f"computed again (the file is kept as {path.name}.damaged)")
            with contextlib.suppress(OSError):
                path.replace(path.with_name(path.name + ".damaged"))
        self._damaged = []
        return problems

    def _unpack(self, run_ids: set[str]) -> None:
        """Remove ``run_ids`` from every pack (they are stored anew)."""
        packed = self._packs()
        touched: set[Path] = set()
        for r in run_ids:
            touched |= self._holders.pop(r, set())
            packed.pop(r, None)
        for path in touched:
            records, _ = read_pack(path)
            if records is None:
                continue
            rest = {k: v for k, v in records.items() if k not in run_ids}
            if rest:
                atomic_write(path, pack_bytes(rest))
            else:
                path.unlink(missing_ok=True)

    def write_table(self, rows: list[dict[str, Any]]) -> list[str]:
        """Write ``metrics.csv`` and ``metrics.parquet``; their names."""
        text = to_csv(rows).encode()
        self._table_digest = hashlib.sha256(text).hexdigest()
        update_file(self.root / "metrics.csv", text)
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
        update_file(self.root / "metrics.parquet", sink.getvalue().to_pybytes())
        written.append("metrics.parquet")
        return written

    def write_report_table(self, name: str, text: str) -> Path:
        """Write ``tables/<name>``, a long table of the report; its path.

        Raises
        ------
        StudyError
            ``name`` is not one file name, ``tables/`` is a symbolic link, or
            the file cannot be written.
        """
        check_name(name, "report table", self.root)
        folder = self.root / "tables"
        check_no_link(folder, self.root, "report tables folder")
        path = folder / name
        try:
            folder.mkdir(exist_ok=True)
            atomic_write(path, text.encode())
        except OSError as exc:
            raise StudyError(f"{exc.filename or path}: cannot write the report table "
                             f"({exc.strerror or exc}); make the results folder writable "
                             "or copy it, then draw the report again") from None
        return path

    def write_environment(self, environment: dict[str, Any]) -> None:
        """Write ``environment.json`` with the SHA-256 of ``metrics.csv``."""
        if self._table_digest is not None:
            environment = {**environment, TABLE_CHECKSUM: self._table_digest}
        update_file(self.root / "environment.json", _json_bytes(environment))

    def write_timing(self, timing: dict[str, Any]) -> None:
        """Write ``timing.json``."""
        atomic_write(self.root / "timing.json", _json_bytes(timing))

    # -- records ---------------------------------------------------------------------------

    def _read_record(self, run_id: str) -> tuple[dict[str, Any] | None, Path, str | None]:
        """``(record, file, problem)``, from ``runs/<id>.json`` or else the packs."""
        path = self.run_file(run_id, ".json")
        if run_id in self._records:
            return self._records[run_id], path, None
        try:
            rec = json.loads(read_bytes(path, MAX_FILE_BYTES, "run record"))
        except FileNotFoundError:
            packed = self._packs().get(run_id)
            if packed is None:
                return None, path, None
            rec, pack = packed
            path = pack
        except StudyError as exc:  # a link, a special file, too large
            return None, path, f"cannot be used ({exc})"
        except (OSError, ValueError) as exc:  # JSONDecodeError, UnicodeDecodeError
            return None, path, f"is not a readable JSON record ({type(exc).__name__}: {exc})"
        where = "" if path.suffix == ".json" and path.stem == run_id else \
            f"(in the pack {path.name}) "
        if isinstance(rec, dict):
            problem = format_problem(rec.get("format"), RECORD_FORMAT, "a run record")
            if problem is not None:
                raise self.refuse_format(path, f"the record of run {run_id} {where}{problem}")
        problem = record_problem(rec, run_id)
        if problem is not None:
            return None, path, f"{where}{problem}"
        self._records[run_id] = rec
        return rec, path, None

    def record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of a run, or ``None``; a :class:`StudyError` if it is of
        another format."""
        return self._read_record(run_id)[0]

    def check(self, run_id: str, fingerprint: str) -> tuple[bool, str | None]:
        """Whether run ``run_id`` can be reused, and a warning if its files are damaged.

        Returns
        -------
        reuse : bool
            The run finished ``"ok"`` with this fingerprint and its ``.npz`` belongs to it.
        warning : str or None
            Why a damaged, edited or misplaced run is computed again, naming the file.

        Raises
        ------
        StudyError
            A record or series of another format.
        """
        npz_path = self.run_file(run_id, ".npz")
        rerun = "; computing the run again"
        rec, path, problem = self._read_record(run_id)
        if problem is not None:
            return False, f"{path}: the run's record {problem}{rerun}"
        if rec is None or rec["status"] != "ok":
            return False, None
        if rec["fingerprint"] == fingerprint and rec["series"] == "none":
            return True, None  # metrics only: there is no time series to check
        if rec["series"] == "none":
            return False, None
        problem = self._series_problem(npz_path, run_id, fingerprint, rec[SERIES_CHECKSUM])
        if rec["fingerprint"] != fingerprint:
            # a changed study or robot, unless the series says the record was edited
            if problem is None:
                return False, (f"{path}: the run's record has fingerprint "
                               f"{rec['fingerprint']!r}, its time series {fingerprint!r} "
                               f"(the record was edited){rerun}")
            return False, None
        if problem is not None:
            return False, f"{npz_path}: the run's time series {problem}{rerun}"
        return True, None

    def _series_problem(self, path: Path, run_id: str, fingerprint: str, checksum: str
                        ) -> str | None:
        """What is wrong with ``runs/<id>.npz`` as the series of the run whose record keeps
        ``checksum`` and ``fingerprint``, or ``None``; another format refused."""
        try:
            data = read_bytes(path, MAX_SERIES_BYTES, "time series")
        except FileNotFoundError:
            return "is missing"
        except StudyError as exc:  # a link, a special file, too large: named in the text
            return f"cannot be used ({exc})"
        except OSError as exc:
            return f"cannot be read ({exc.strerror or exc})"
        return self._bytes_problem(path, data, run_id, fingerprint, checksum)

    def _bytes_problem(self, path: Path, data: bytes, run_id: str, fingerprint: str,
                       checksum: str) -> str | None:
        """:func:`~qpguide.results.integrity.series_bytes_problem`, another format refused."""
        try:
            return series_bytes_problem(data, run_id, fingerprint, checksum)
        except OtherFormatError as exc:
            raise self.refuse_format(path, f"the time series of run {run_id} {exc.text}"
                                     ) from None

    def summarise(self, run_ids: Sequence[str], seed: int | None) -> dict[str, Any]:
        """The ``environment.json`` of the runs ``run_ids`` that have a record."""
        stamps = []
        for run_id in run_ids:
            rec = self.record(run_id)
            if rec is not None:
                stamps.append(rec["provenance"])
        return summarise_provenance(stamps, seed)

    def table_rows(self, runs: Sequence[tuple[str, Mapping[str, Any]]],
                   feasibility: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """One row of ``metrics.csv`` per run (run id, its axes) that has a record, in order."""
        feas = {(f["robot"], f["reference"]): f for f in feasibility}
        rows = []
        for run_id, axes in runs:
            rec = self.record(run_id)
            if rec is None:
                continue
            f = feas.get((axes["robot"], axes["reference"]), {})
            row: dict[str, Any] = {"run_id": run_id, **axes, "status": rec["status"],
                                   "error": rec["error"]}
            row.update({k: rec["metrics"].get(k, math.nan) for k in METRIC_FIELDS})
            row.update({k: f.get(k, math.nan) for k in FEASIBILITY_COLUMNS})
            row["wall_time"] = rec["wall_time"]
            row["n_warnings"] = len(rec["warnings"])
            rows.append(row)
        return rows

    # -- reading (the report) ----------------------------------------------------------------

    def require_complete(self) -> None:
        """Refuse a folder that is missing, lacks :data:`REQUIRED_FILES` or is of
        another format (:class:`StudyError`)."""
        if not self.root.is_dir():
            raise StudyError(f"{self.root}: results folder not found (run 'qpguide run "
                             "STUDY.toml' first, or check the path)")
        self.check_links()
        missing = [n for n in REQUIRED_FILES if not (self.root / n).exists()]
        if missing:
            raise StudyError(f"{self.root}: not a complete results folder, missing "
                             f"{', '.join(missing)} (rerun 'qpguide run' on the study to "
                             "finish it)")
        env = self.read_json("environment.json")
        found = env.get("format") if isinstance(env, dict) else None
        problem = format_problem(found, RECORD_FORMAT, "a results folder")
        if problem is not None:
            raise self.refuse_format(self.root / "environment.json", problem)

    def _parse(self, name: str, what: str, parse: Callable[[bytes], Any]) -> Any:
        """``parse`` of the bytes of file ``name``; a :class:`StudyError` naming it."""
        p = self.root / name
        try:
            return parse(read_bytes(p, MAX_FILE_BYTES, what))
        except FileNotFoundError:
            raise StudyError(f"{p}: missing (rerun 'qpguide run' on the study to write it)"
                             ) from None
        except (OSError, ValueError) as exc:  # JSON, TOML, CSV or UTF-8 errors
            raise self.refuse_damage(p, f"not a readable {what} ({type(exc).__name__}: "
                                     f"{exc})") from None

    def read_json(self, name: str) -> Any:
        """A JSON file of the folder, parsed (:meth:`_parse`)."""
        return self._parse(name, "JSON file", json.loads)

    def feasibility(self) -> list[dict[str, Any]]:
        """``feasibility.json`` (eqs. (36)-(37) per robot and reference), checked: a
        :class:`StudyError` if it is missing, not JSON or not of that shape."""
        p = self.root / "feasibility.json"
        data = self.read_json("feasibility.json")
        if not isinstance(data, list):
            raise self.refuse_damage(p, f"is not a JSON list but {type(data).__name__}")
        for i, f in enumerate(data):
            ok = (isinstance(f, dict) and isinstance(f.get("robot"), str)
                  and isinstance(f.get("reference"), str) and isinstance(f.get("text"), str)
                  and all(isinstance(f.get(k), (int, float)) for k in FEASIBILITY_COLUMNS))
            if not ok:
                raise self.refuse_damage(p, f"entry {i} is not a feasibility record (robot, "
                                         f"reference, text, {', '.join(FEASIBILITY_COLUMNS)})")
        return data

    def environment(self) -> dict[str, Any] | None:
        """The stored ``environment.json``, or ``None`` (none yet, or not readable)."""
        try:
            env = self.read_json("environment.json")
        except StudyError:
            return None
        return env if isinstance(env, dict) else None

    def timing(self) -> dict[str, Any]:
        """``timing.json``, or ``{}`` before the first invocation finished."""
        if not os.path.lexists(self.root / "timing.json"):
            return {}
        t: dict[str, Any] = self.read_json("timing.json")
        return t

    def study(self) -> dict[str, Any]:
        """The study file as run, parsed (:meth:`_parse`)."""
        return self._parse("study.toml", "study file", _toml)

    def model_file(self, name: str) -> dict[str, Any]:
        """The copy ``models/<name>.toml`` of robot ``name``'s model file, parsed."""
        check_name(name, "robot", self.root / "metrics.csv")
        return self._parse(f"models/{name}.toml", "robot model", _toml)

    def table(self) -> list[dict[str, Any]]:
        """The rows of ``metrics.csv``, verified against :data:`TABLE_CHECKSUM`; a
        :class:`StudyError` if it is missing, cut, edited or not CSV."""
        p = self.root / "metrics.csv"
        data, rows = self._parse("metrics.csv", "metrics table",
                                 lambda b: (b, parse_csv(b.decode())))
        for row in rows:
            check_name(str(row["run_id"]), "run id", p)
        env = self.environment() or {}
        if env.get(TABLE_CHECKSUM) != hashlib.sha256(data).hexdigest():
            raise self.refuse_damage(p, "does not have the checksum (sha256) that "
                                     "environment.json keeps: rows were removed, cut or edited")
        return rows

    def check_row(self, row: Mapping[str, Any]) -> None:
        """Refuse (:class:`StudyError`) a row of ``metrics.csv`` whose status or a
        metric differs from its run's verified record."""
        run_id = str(row["run_id"])
        rec = self.verified_record(run_id)
        expected = {"status": rec["status"],
                    **{k: rec["metrics"].get(k, math.nan) for k in METRIC_FIELDS}}
        for key, want in expected.items():
            got = row.get(key)
            same = got == want or (isinstance(got, float) and isinstance(want, float)
                                   and math.isnan(got) and math.isnan(want))
            if not same:
                raise self.refuse_damage(self.root / "metrics.csv",
                                         f"run {run_id}: {key} is {got!r} in the table but "
                                         f"{want!r} in the run's record (the table was "
                                         "edited)")

    def verified_record(self, run_id: str) -> dict[str, Any]:
        """The record of a run; a :class:`StudyError` if it is missing, damaged or of
        another format."""
        rec, path, problem = self._read_record(run_id)
        if problem is not None:
            raise self.refuse_damage(path, f"the run's record {problem}")
        if rec is None:
            if self._damaged:
                pack, why = self._damaged[0]
                raise self.refuse_damage(pack, f"the pack of run records {why}")
            raise self.refuse_damage(path, "the record of this run is missing")
        return rec

    def verified_series(self, run_id: str) -> bytes:
        """The bytes of ``runs/<id>.npz``, checked against the run's record; a
        :class:`StudyError` if the run kept none or it does not belong."""
        rec = self.verified_record(run_id)
        path = self.run_file(run_id, ".npz")
        if rec["series"] == "none" or rec["status"] != "ok":
            raise StudyError(f"{self.root}: run {run_id} kept its metrics only ([storage] "
                             "series = \"none\" in the study, or a failed run); set series = "
                             "\"full\" or \"decimated\" and rerun the study for its time series")
        try:
            data = read_bytes(path, MAX_SERIES_BYTES, "time series")
        except FileNotFoundError:
            raise self.refuse_damage(path, "the time series of this finished run is missing"
                                     ) from None
        except OSError as exc:
            raise self.refuse_damage(path, f"the run's time series cannot be read "
                                     f"({exc.strerror or exc})") from None
        problem = self._bytes_problem(path, data, run_id, rec["fingerprint"],
                                      rec[SERIES_CHECKSUM])
        if problem is not None:
            raise self.refuse_damage(path, f"the run's time series {problem}")
        return data

    def series(self, run_id: str) -> SimResult:
        """The time series of a run, verified (:meth:`verified_series`) and decoded."""
        data = self.verified_series(run_id)
        try:
            return SimResult.from_npz(io.BytesIO(data))
        except ValueError as exc:
            raise self.refuse_damage(self.run_file(run_id, ".npz"),
                                     f"the run's time series cannot be decoded ({exc})"
                                     ) from None

    def model_overrides(self, name: str) -> dict[str, Any]:
        """The dotted keys that rebuild robot ``name`` from its copy in ``models/``; a
        :class:`StudyError` if ``<name>.overrides.json`` is missing or not a table."""
        check_name(name, "robot", self.root / "metrics.csv")
        extra = self.models / f"{name}.overrides.json"
        try:
            data = json.loads(read_bytes(extra, MAX_FILE_BYTES, "robot overrides"))
        except FileNotFoundError:
            raise self.refuse_format(extra, "missing: the copy of robot "
                                     f"'{name}' of a folder of an older format") from None
        except (OSError, ValueError) as exc:
            raise StudyError(f"{extra}: not valid JSON ({exc}); run the study again to "
                             "rewrite it") from None
        if not isinstance(data, dict):
            raise StudyError(f"{extra}: must be a JSON object of dotted keys; run the study "
                             "again to rewrite it")
        return data

    def robot(self, name: str) -> Robot:
        """The robot as copied into the folder; a :class:`StudyError` if the copy or
        its MJCF is a link or not in ``models/``."""
        overrides = self.model_overrides(name)
        path = self.models / f"{name}.toml"
        check_no_link(path, self.root, "robot model")
        mjcf = overrides.get("contact.mjcf")
        if mjcf is not None:
            check_name(str(mjcf), "MJCF copy", self.models / f"{name}.overrides.json")
            check_no_link(self.models / str(mjcf), self.root, "MJCF copy")
        return load_robot(path, overrides=overrides)
