"""Reading a results folder written by ``qpguide run``: data only.

The report is built from these files and nothing else (no controller, no
simulator): the metrics table, the per-run time series, the study file as
run, the environment record and the copies of the robot model files. They
are read through the folder's owner,
:class:`~qpguide.results.folder.ResultsFolder`.

Opening a folder verifies it (:meth:`Results.verify`): every run of the
metrics table has a record that parses, and every finished run a time
series that belongs to it (the SHA-256 its record keeps, and the run id
and fingerprint in the series' ``meta``); a damaged folder is refused with
a :class:`~qpguide.errors.StudyError` naming the file, rather than drawn
from the wrong data or failing halfway through the report. A folder of
another format is refused too, naming the file and the command that
rebuilds it (``qpguide run STUDY --fresh -o FOLDER``).
"""

from __future__ import annotations

import dataclasses
from functools import cached_property
from pathlib import Path
from typing import Any

from qpguide.metrics import HEADING_TOL, ORDER_MARGIN, POSITION_TOL
from qpguide.results.folder import ResultsFolder
from qpguide.results.table import with_order
from qpguide.robot.model import Robot
from qpguide.sim.result import SimResult

__all__ = ["Results"]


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
        writes, is of another format, or a run's record or time series is
        damaged or does not belong to its run (:meth:`verify`).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.folder = ResultsFolder(self.root)
        self.folder.require_complete()
        self._runs: dict[str, SimResult] = {}
        self.verify()

    @cached_property
    def study(self) -> dict[str, Any]:
        """The study file as run, parsed."""
        return self.folder.study()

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
        env: dict[str, Any] = self.folder.read_json("environment.json")
        return env

    @cached_property
    def provenance(self) -> str:
        """Which code computed the runs, and when: one sentence from ``environment.json``.

        E.g. "110 runs computed at a07be60 (clean) on 2026-12-15 11:13 UTC", or
        runs per revision when they differ.
        """
        prov = self.environment.get("provenance")
        text = prov.get("text") if isinstance(prov, dict) else None
        if not isinstance(text, str):
            raise self.folder.refuse_damage(self.root / "environment.json",
                                            "it lacks the provenance of the runs "
                                            "('provenance.text')")
        return text

    @cached_property
    def feasibility(self) -> list[dict[str, Any]]:
        return self.folder.feasibility()

    @cached_property
    def timing(self) -> dict[str, Any]:
        return self.folder.timing()

    @property
    def order_margin(self) -> float:
        """``[tolerances] order_margin`` of the study (default of qpguide.metrics)."""
        return float(self.study.get("tolerances", {}).get("order_margin", ORDER_MARGIN))

    @cached_property
    def rows(self) -> list[dict[str, Any]]:
        """The metrics table, one dict per run, in run order, with the order each run tests
        (``"order"``, :func:`qpguide.results.table.with_order`)."""
        return with_order(self.folder.table(), *self.tolerances, self.order_margin)

    def verify(self) -> None:
        """Check that every run of the metrics table has its files, and that they belong to it.

        ``metrics.csv`` has the checksum ``environment.json`` keeps, and
        every row its record's status and metrics. For every row: its
        record parses (a JSON object of format 3, with the checksum of its
        contents, with a ``status`` of ``"ok"`` or ``"error"``, a string
        ``fingerprint``, this run id, ...); for a finished run that kept a
        time series, ``runs/<id>.npz`` exists, has the SHA-256 the record
        keeps (``"series_sha256"``), is of the compact format, and its
        ``meta`` names this run and the record's fingerprint.

        Reading every series once costs about as much as hashing it: well
        under a second for the 35 MB of an 800-run study.

        Raises
        ------
        StudyError
            Naming the file, what is wrong with it and the fix (rerun the
            study into this folder: the resume recomputes exactly the damaged
            runs; a folder of another format: rebuild it with ``--fresh``).
        """
        for row in self.rows:
            run_id = str(row["run_id"])
            self.folder.check_row(row)
            rec = self.record(run_id)
            if rec["status"] != "ok" and row.get("status") != "ok":
                continue
            if self.has_series(run_id):
                self.folder.verified_series(run_id)

    def has_series(self, run_id: str) -> bool:
        """Whether the run kept a time series (not with ``[storage] series = "none"``)."""
        return self.record(run_id)["series"] != "none"

    def run(self, run_id: str) -> SimResult:
        """Time series of one run (cached), verified against its record (:meth:`verify`).

        Raises
        ------
        StudyError
            The run kept no time series (:meth:`has_series`), or its file is
            missing or damaged.
        """
        if run_id not in self._runs:
            self._runs[run_id] = self.folder.series(run_id)
        return self._runs[run_id]

    def record(self, run_id: str) -> dict[str, Any]:
        """The JSON record of one run (``runs/<id>.json`` or its batch's pack; cached).

        Raises
        ------
        StudyError
            The record is missing, is not JSON, lacks a key or has one of the
            wrong type, or is of another format (:meth:`verify`).
        """
        return self.folder.verified_record(run_id)

    def forget(self) -> None:
        """Drop cached time series (large studies)."""
        self._runs.clear()

    def robot(self, name: str) -> Robot:
        """The robot model as copied into the results folder (with the study's overrides).

        Its ``source`` is the copy's path relative to the folder
        (``models/<name>.toml``), not where the folder happened to be on the
        machine that ran the study, so that no page prints a machine path.
        """
        robot = self.folder.robot(name)
        return dataclasses.replace(robot, source=f"models/{name}.toml")

    def robot_overrides(self, name: str) -> dict[str, Any]:
        """:meth:`qpguide.results.folder.ResultsFolder.model_overrides` of the folder."""
        return self.folder.model_overrides(name)

    def robots(self) -> list[str]:
        """Robot labels in run order."""
        return list(dict.fromkeys(r["robot"] for r in self.rows))
