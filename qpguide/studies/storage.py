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
    <results>/runs/batch-<h>.json the records of one batch of runs, together
                                  (:mod:`qpguide.results.packs`)
    <results>/metrics.csv         one row per run (and metrics.parquet)

What a run keeps of its time series is the study's ``[storage] series``:
``"full"`` (default) every series as below; ``"decimated"`` the run at every
``m``-th guidance instant, at most 301 of them
(:meth:`~qpguide.sim.result.SimResult.decimated`), enough for the report's
plots; ``"none"`` no ``.npz`` at all (the record says ``"series": "none"``).
Metrics are always computed from the full run. Runs executed as one batch
(:func:`~qpguide.studies.execute.execute_batch`) are stored with
:meth:`ResultsFolder.store_batch`: their series one file each, then their
records in one pack file; a record lives in one place only.

Every file is written to a temporary name in the same folder and moved into
place with :func:`os.replace`, so a killed study leaves whole files only. A
run's ``.json`` (or its batch's pack) is written after its ``.npz`` and marks
it finished; a
resumed study skips a run whose record exists with status ``"ok"`` and the
same fingerprint (changing the study or the robot file reruns it). Runs that
raised are recorded with their error and run again on resume.

Verified results
----------------
A run's record keeps the SHA-256 of its ``.npz`` (``"series_sha256"``), and
the ``meta`` of the ``.npz`` keeps the run id and fingerprint of its record
(``run_id``, ``fingerprint``). A resumed study reuses a run only if its
record parses (a JSON object with ``status``, ``error``, ``fingerprint``,
``metrics`` and ``wall_time`` of the right types), its ``.npz`` has that
checksum and its ``meta`` names the same run and fingerprint
(:meth:`ResultsFolder.check`); otherwise the run is computed again, with a
warning naming the file when the file is damaged rather than merely out of
date. Records of earlier versions have no checksum: for them the zip's own
CRCs are checked instead, and the ``meta`` as far as it goes (files without
a fingerprint in their ``meta`` are compared by run id only). ``qpguide
report`` checks the same (:class:`qpguide.reporting.results.Results`) and
refuses a damaged folder.

Before any run, :meth:`ResultsFolder.check_writable` makes the folder and
``runs/`` and creates and removes a file in each: a file in the way, a
read-only folder or a full disk is a :class:`~qpguide.errors.StudyError`
naming the path, not an ``OSError`` after the first run.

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

import contextlib
import hashlib
import json
import math
import os
import secrets
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.results.integrity import (
    SERIES_CHECKSUM,
    record_problem,
    series_fingerprint,
    series_problem,
)
from qpguide.results.packs import index_packs, pack_bytes, pack_name, read_pack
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

__all__ = ["ResultsFolder", "run_provenance", "summarise_provenance", "describe_provenance",
           "record_problem", "series_problem", "SERIES_CHECKSUM"]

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
        self._packed: dict[str, tuple[dict[str, Any], Path]] | None = None
        self._holders: dict[str, set[Path]] = {}
        self.pack_problems: list[str] = []
        """Packs that could not be read (their runs count as not run), one text each."""

    def run_file(self, run_id: str, suffix: str) -> Path:
        return self.runs / f"{run_id}{suffix}"

    def check_writable(self) -> None:
        """Make the folder and ``runs/``, and create and remove a file in each.

        Raises
        ------
        StudyError
            A file is in the way of the folder or of ``runs/``, or a folder
            cannot be created or written (read-only, no space left); the
            message names the path.
        """
        fix = "choose another -o folder"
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

    def prepare(self, study_text: str, robots: Iterable[RobotSpec],
                feasibility: list[dict[str, Any]]) -> None:
        """Check the folder can be written, then write the study file, robot copies and
        feasibility.

        ``environment.json`` is not touched here: it describes the runs
        present and is written at the end (:meth:`write_environment`).

        Each robot gets its model file as it is (``models/<name>.toml``), a copy
        of any other file it is read from (a user's MJCF, as
        ``models/<name>.<file name>``), and ``models/<name>.overrides.json``:
        the dotted keys that rebuild the study's robot from these copies (its
        overrides, and the MJCF pointed at the copy). The overrides are written
        first, so a copy never sits beside overrides of an older run.

        Raises
        ------
        StudyError
            The folder cannot be written (:meth:`check_writable`).
        """
        self.check_writable()
        with self.writing("the study's files"):
            atomic_write(self.root / "study.toml", study_text.encode())
            atomic_write(self.root / "feasibility.json", _json_bytes(feasibility))
            models = self.root / "models"
            if models.exists() and not models.is_dir():
                raise StudyError(f"{models}: a file is in the way of the models/ folder; "
                                 "move it away or choose another -o folder")
            for rs in robots:
                overrides = dict(rs.overrides)
                for asset in rs.assets():
                    copy = f"{rs.name}.{asset.name}"
                    atomic_write(models / copy, asset.read_bytes())
                    overrides["contact.mjcf"] = copy
                atomic_write(models / f"{rs.name}.overrides.json", _json_bytes(overrides))
                atomic_write(models / f"{rs.name}.toml", rs.path.read_bytes())

    def _packs(self) -> dict[str, tuple[dict[str, Any], Path]]:
        """Run id -> (record, pack file) of every record pack (:mod:`qpguide.results.packs`).

        Read once. A pack that cannot be read is renamed ``<name>.damaged`` (kept
        for inspection, out of the way of the report) and its problem noted in
        :attr:`pack_problems`: its runs count as not run. Where a run is in
        several packs (a write interrupted before the older copy was removed),
        the newest pack's record counts; :meth:`_unpack` removes every copy.
        """
        if self._packed is None:
            index = index_packs(self.runs)
            self._packed, self._holders = index.records, index.holders
            for path, problem in index.damaged:
                self.pack_problems.append(f"{path}: the pack of run records {problem}; its "
                                          f"runs are computed again (the file is kept as "
                                          f"{path.name}.damaged)")
                with contextlib.suppress(OSError):
                    path.replace(path.with_name(path.name + ".damaged"))
        return self._packed

    def damaged_packs(self) -> list[str]:
        """What is wrong with each record pack that cannot be read (moved aside, its runs
        computed again), one text each naming the file."""
        self._packs()
        return list(self.pack_problems)

    def _read_record(self, run_id: str) -> tuple[dict[str, Any] | None, str | None]:
        """The stored record of a run and ``None``, or ``None`` and what is wrong with it
        (``None`` and ``None``: there is no record). ``runs/<id>.json`` first, then the
        record packs."""
        p = self.run_file(run_id, ".json")
        try:
            with open(p, encoding="utf-8") as f:
                rec = json.load(f)
        except FileNotFoundError:
            packed = self._packs().get(run_id)
            if packed is None:
                return None, None
            rec, pack = packed
            problem = record_problem(rec, run_id)
            if problem is not None:
                return None, f"(in the pack {pack.name}) {problem}"
            return rec, None
        except (OSError, ValueError) as exc:  # JSONDecodeError, UnicodeDecodeError
            return None, f"is not a readable JSON record ({type(exc).__name__}: {exc})"
        problem = record_problem(rec, run_id)
        if problem is not None:
            return None, problem
        return rec, None

    def record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of a run, or ``None`` (none, or one that does not parse:
        :func:`record_problem`)."""
        return self._read_record(run_id)[0]

    def check(self, spec: RunSpec, fingerprint: str) -> tuple[bool, str | None]:
        """Whether ``spec`` can be reused, and a warning if its files are damaged.

        Returns
        -------
        reuse : bool
            The run finished with status ``"ok"`` and this fingerprint, and
            its ``.npz`` belongs to its record (:func:`series_problem`).
        warning : str or None
            Why the run is computed again when a file is damaged, edited or
            does not belong to its run (naming the file); ``None`` when it is
            reused, has no record, failed, or was computed for another study
            or robot (the usual reasons to run it again).
        """
        json_path = self.run_file(spec.run_id, ".json")
        npz_path = self.run_file(spec.run_id, ".npz")
        rerun = "; computing the run again"
        rec, problem = self._read_record(spec.run_id)
        if problem is not None:
            return False, f"{json_path}: the run's record {problem}{rerun}"
        if rec is None or rec["status"] != "ok":
            return False, None
        checksum = rec.get(SERIES_CHECKSUM)
        if rec["fingerprint"] == fingerprint and rec.get("series", "full") == "none":
            return True, None  # metrics only: there is no time series to check
        if rec["fingerprint"] != fingerprint:
            # a changed study or robot, unless the series says the record was edited
            if series_fingerprint(npz_path) == fingerprint:
                return False, (f"{json_path}: the run's record has fingerprint "
                               f"{rec['fingerprint']!r}, its time series {fingerprint!r} "
                               f"(the record was edited){rerun}")
            return False, None
        problem = series_problem(npz_path, spec.run_id, fingerprint, checksum)
        if problem is not None:
            return False, f"{npz_path}: the run's time series {problem}{rerun}"
        return True, None

    def finished(self, spec: RunSpec, fingerprint: str) -> bool:
        """Whether ``spec`` already ran successfully with this fingerprint (:meth:`check`)."""
        return self.check(spec, fingerprint)[0]

    def store(self, outcome: RunOutcome) -> None:
        """Write a run's time series (if any) and then its record, each atomically.

        The record gets the SHA-256 of the series (``"series_sha256"``).

        Raises
        ------
        StudyError
            A file cannot be written (no space left, the folder became read-only).
        """
        with self.writing(f"run {outcome.run_id}"):
            if outcome.npz is not None:
                outcome.record[SERIES_CHECKSUM] = hashlib.sha256(outcome.npz).hexdigest()
                atomic_write(self.run_file(outcome.run_id, ".npz"), outcome.npz)
            else:
                outcome.record.pop(SERIES_CHECKSUM, None)
                stale = self.run_file(outcome.run_id, ".npz")
                if stale.exists():
                    stale.unlink()
            atomic_write(self.run_file(outcome.run_id, ".json"), _json_bytes(outcome.record))
            self._unpack({outcome.run_id})

    def store_batch(self, outcomes: Sequence[RunOutcome]) -> None:
        """Write the time series of a batch of runs (those that keep one), then their
        records as one pack (:mod:`qpguide.results.packs`), each file atomically.

        Records of these runs stored earlier elsewhere (their own ``.json``, or
        another pack) are removed afterwards, so every record lives in one place.

        Raises
        ------
        StudyError
            A file cannot be written (no space left, the folder became read-only).
        """
        if len(outcomes) == 1:
            self.store(outcomes[0])
            return
        ids = [o.run_id for o in outcomes]
        name = pack_name(ids)
        self._packs()  # where these runs are stored now, read before anything is written
        with self.writing(f"the batch of runs {ids[0]} ... ({len(ids)} runs)"):
            for o in outcomes:
                stale = self.run_file(o.run_id, ".npz")
                if o.npz is not None:
                    o.record[SERIES_CHECKSUM] = hashlib.sha256(o.npz).hexdigest()
                    atomic_write(stale, o.npz)
                else:
                    o.record.pop(SERIES_CHECKSUM, None)
                    if stale.exists():
                        stale.unlink()
            path = self.runs / name
            atomic_write(path, pack_bytes({o.run_id: o.record for o in outcomes}))
            for run_id in ids:
                self.run_file(run_id, ".json").unlink(missing_ok=True)
            self._unpack(set(ids), keep=path)
            packed = self._packs()
            for o in outcomes:
                packed[o.run_id] = (o.record, path)
                self._holders[o.run_id] = {path}

    def _unpack(self, run_ids: set[str], keep: Path | None = None) -> None:
        """Remove ``run_ids`` from every pack but ``keep`` (they are stored anew)."""
        packed = self._packs()
        touched: set[Path] = set()
        for r in run_ids:
            touched |= self._holders.get(r, set())
        if keep is not None:
            touched.discard(keep)
        for r in run_ids:
            held = self._holders.get(r)
            if held is not None:
                held.intersection_update({keep} if keep is not None else set())
                if not held:
                    del self._holders[r]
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

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold an exclusive lock on the folder (one writer at a time; POSIX ``flock``).

        Raises
        ------
        StudyError
            Another process holds the lock, or the folder cannot be written
            (:meth:`check_writable`).
        """
        self.check_writable()
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock, as before
            yield
            return
        try:
            f = open(self.root / ".lock", "w")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise StudyError(f"{self.root / '.lock'}: cannot create the lock file "
                             f"({exc.strerror or exc}); choose another -o folder") from None
        with f:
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

