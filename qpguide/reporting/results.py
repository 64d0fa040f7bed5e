"""Reading a results folder written by ``qpguide run``: data only.

The report is built from these files and nothing else (no controller, no
simulator): the metrics table, the per-run time series, the study file as
run, the environment record and the copies of the robot model files.

Opening a folder verifies it (:meth:`Results.verify`): every run of the
metrics table has a record that parses, and every finished run a time
series that belongs to it (the SHA-256 its record keeps, and the run id
and fingerprint in the series' ``meta``); a damaged folder is refused with
a :class:`~qpguide.errors.StudyError` naming the file, rather than drawn
from the wrong data or failing halfway through the report.
"""

from __future__ import annotations

import io
import json
import tomllib
from functools import cached_property
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.metrics import HEADING_TOL, ORDER_MARGIN, POSITION_TOL
from qpguide.results.integrity import SERIES_CHECKSUM, record_problem, series_bytes_problem
from qpguide.results.packs import index_packs
from qpguide.results.table import read_csv, with_order
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult

__all__ = ["Results"]

_REQUIRED = ("study.toml", "environment.json", "feasibility.json", "metrics.csv")

class Results:
    """A results folder, read lazily.

    Parameters
    ----------
    root : str or Path
        Folder written by ``qpguide run``.

    Raises
    ------
    StudyError
        The folder does not exist, lacks one of the files ``qpguide run``
        writes, or a run's record or time series is damaged or does not
        belong to its run (:meth:`verify`).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise StudyError(f"{self.root}: results folder not found (run 'qpguide run "
                             "STUDY.toml' first, or check the path)")
        missing = [n for n in _REQUIRED if not (self.root / n).exists()]
        if missing:
            raise StudyError(f"{self.root}: not a complete results folder, missing "
                             f"{', '.join(missing)} (rerun 'qpguide run' on the study to "
                             "finish it)")
        self._runs: dict[str, SimResult] = {}
        self._records: dict[str, dict[str, Any]] = {}
        self._packed: dict[str, tuple[Any, Path]] | None = None
        self.verify()

    def _json(self, name: str) -> Any:
        with open(self.root / name, encoding="utf-8") as f:
            return json.load(f)

    @cached_property
    def study(self) -> dict[str, Any]:
        """The study file as run, parsed."""
        with open(self.root / "study.toml", "rb") as f:
            return tomllib.load(f)

    @property
    def tolerances(self) -> tuple[float, float]:
        """Position [m] and heading [rad] tolerances of the study (defaults of qpguide.metrics)."""
        tol = self.study.get("tolerances", {})
        return (float(tol.get("position", POSITION_TOL)), float(tol.get("heading", HEADING_TOL)))

    @property
    def name(self) -> str:
        return str(self.study.get("name", self.root.name))

    @cached_property
    def environment(self) -> dict[str, Any]:
        env: dict[str, Any] = self._json("environment.json")
        return env

    @cached_property
    def provenance(self) -> str:
        """Which code computed the runs, and when: one sentence from ``environment.json``.

        E.g. "110 runs computed at a07be60 (clean) on 2026-12-15 11:13 UTC", or
        runs per revision when they differ. A folder written before runs kept
        their provenance states the one revision and date it recorded.
        """
        env = self.environment
        prov = env.get("provenance")
        if isinstance(prov, dict) and prov.get("text"):
            return str(prov["text"])
        rev = str(env.get("git_revision", "unknown"))
        if rev in ("", "unknown"):
            at = "an unknown revision"
        else:
            state = "uncommitted changes" if rev.endswith("+dirty") else "clean"
            at = f"{rev.removesuffix('+dirty')[:7]} ({state})"
        date = str(env.get("date", ""))[:16]
        n = len(self.rows)
        return (f"{n} {'run' if n == 1 else 'runs'} computed at {at} on "
                f"{date + ' UTC' if date else 'an unknown date'}")

    @cached_property
    def feasibility(self) -> list[dict[str, Any]]:
        feas: list[dict[str, Any]] = self._json("feasibility.json")
        return feas

    @cached_property
    def timing(self) -> dict[str, Any]:
        if not (self.root / "timing.json").exists():
            return {}
        t: dict[str, Any] = self._json("timing.json")
        return t

    @property
    def order_margin(self) -> float:
        """``[tolerances] order_margin`` of the study (default of qpguide.metrics)."""
        return float(self.study.get("tolerances", {}).get("order_margin", ORDER_MARGIN))

    @cached_property
    def rows(self) -> list[dict[str, Any]]:
        """The metrics table, one dict per run, in run order, with the order each run tests
        (``"order"``, :func:`qpguide.results.table.with_order`)."""
        return with_order(read_csv(self.root / "metrics.csv"), *self.tolerances,
                          self.order_margin)

    def _refuse(self, path: Path, problem: str) -> StudyError:
        return StudyError(f"{path}: {problem}; rerun `qpguide run STUDY -o {self.root}` (STUDY: "
                          "the study file of these results) to recompute it")

    def verify(self) -> None:
        """Check that every run of the metrics table has its files, and that they belong to it.

        For every row of ``metrics.csv``: ``runs/<id>.json`` parses (a JSON
        object with a ``status`` of ``"ok"`` or ``"error"``, a string
        ``fingerprint`` and, if it has one, this run id); for a finished run
        ``runs/<id>.npz`` exists, has the SHA-256 the record keeps
        (``"series_sha256"``), opens, and its ``meta`` names this run and
        the record's fingerprint.

        Folders of earlier versions are verified as far as they carry the
        data: a record without a checksum has the CRCs of its zip checked
        instead, and a series whose ``meta`` has no fingerprint (or no run
        id) is not compared on it. Such folders still load.

        Reading every series once costs about as much as hashing it: well
        under a second for the 35 MB of an 800-run study.

        Raises
        ------
        StudyError
            Naming the file, what is wrong with it and the fix (rerun the
            study into this folder: the resume recomputes exactly the damaged
            runs).
        """
        for row in self.rows:
            run_id = str(row["run_id"])
            rec = self.record(run_id)
            if rec["status"] != "ok" and row.get("status") != "ok":
                continue
            if not self.has_series(run_id):
                continue
            self._series_bytes(run_id, rec)

    def has_series(self, run_id: str) -> bool:
        """Whether the run kept a time series (not with ``[storage] series = "none"``)."""
        return self.record(run_id).get("series", "full") != "none"

    def _series_bytes(self, run_id: str, rec: dict[str, Any]) -> bytes:
        """The verified bytes of ``runs/<id>.npz`` (:meth:`verify`)."""
        path = self.root / "runs" / f"{run_id}.npz"
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise self._refuse(path, "the time series of this finished run is missing") from None
        except OSError as exc:
            raise self._refuse(path, f"the run's time series cannot be read "
                                     f"({exc.strerror or exc})") from None
        problem = series_bytes_problem(data, run_id, rec["fingerprint"],
                                       rec.get(SERIES_CHECKSUM))
        if problem is not None:
            raise self._refuse(path, f"the run's time series {problem}")
        return data

    def run(self, run_id: str) -> SimResult:
        """Time series of one run (cached), verified against its record (:meth:`verify`).

        Raises
        ------
        StudyError
            The run kept no time series (:meth:`has_series`), or its file is
            missing or damaged.
        """
        if not self.has_series(run_id):
            raise StudyError(f"{self.root}: run {run_id} kept its metrics only ([storage] "
                             "series = \"none\" in the study); set series = \"full\" or "
                             "\"decimated\" and rerun the study for its time series")
        if run_id not in self._runs:
            data = self._series_bytes(run_id, self.record(run_id))
            try:
                sim = SimResult.from_npz(io.BytesIO(data))
            except ValueError as exc:
                raise self._refuse(self.root / "runs" / f"{run_id}.npz",
                                   f"the run's time series cannot be decoded ({exc})") from None
            self._runs[run_id] = sim
        return self._runs[run_id]

    def record(self, run_id: str) -> dict[str, Any]:
        """The JSON record of one run (``runs/<id>.json``; cached).

        Raises
        ------
        StudyError
            The record is missing, is not JSON, or lacks a key or has one of
            the wrong type (:meth:`verify`).
        """
        if run_id in self._records:
            return self._records[run_id]
        path = self.root / "runs" / f"{run_id}.json"
        try:
            with open(path, encoding="utf-8") as f:
                rec = json.load(f)
        except FileNotFoundError:
            packed = self._packs().get(run_id)
            if packed is None:
                raise self._refuse(path, "the record of this run is missing") from None
            rec, path = packed
        except (OSError, ValueError) as exc:  # JSONDecodeError, UnicodeDecodeError
            raise self._refuse(path, f"the run's record is not readable JSON "
                                     f"({type(exc).__name__}: {exc})") from None
        problem = record_problem(rec, run_id)
        if problem is not None:
            raise self._refuse(path, f"the run's record {problem}")
        self._records[run_id] = rec
        return rec

    def _packs(self) -> dict[str, tuple[Any, Path]]:
        """Run id -> (record, pack file) of the record packs (:mod:`qpguide.results.packs`).

        Raises
        ------
        StudyError
            A pack that cannot be read, naming it.
        """
        if self._packed is None:
            index = index_packs(self.root / "runs")
            if index.damaged:
                path, problem = index.damaged[0]
                raise self._refuse(path, f"the pack of run records {problem}")
            self._packed = index.records
        return self._packed

    def forget(self) -> None:
        """Drop cached time series (large studies)."""
        self._runs.clear()

    def robot(self, name: str) -> Robot:
        """The robot model as copied into the results folder (with the study's overrides)."""
        return load_robot(self.root / "models" / f"{name}.toml",
                          overrides=self.robot_overrides(name))

    def robot_overrides(self, name: str) -> dict[str, Any]:
        """The dotted keys that rebuild robot ``name`` from its copy in ``models/``.

        Raises
        ------
        StudyError
            ``models/<name>.overrides.json`` is not a JSON table.
        """
        extra = self.root / "models" / f"{name}.overrides.json"
        if not extra.exists():  # a results folder from before overrides existed
            return {}
        try:
            data = json.loads(extra.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise StudyError(f"{extra}: not valid JSON ({exc}); run the study again to "
                             "rewrite it") from None
        if not isinstance(data, dict):
            raise StudyError(f"{extra}: must be a JSON object of dotted keys; run the study "
                             "again to rewrite it")
        return data

    def robots(self) -> list[str]:
        """Robot labels in run order."""
        return list(dict.fromkeys(r["robot"] for r in self.rows))
