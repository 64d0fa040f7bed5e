"""The report's view of a results folder written by ``qpguide run``, read through
:class:`~qpguide.results.folder.ResultsFolder` alone."""

from __future__ import annotations

import dataclasses
import json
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
    """A results folder written by ``qpguide run``, verified on opening (:meth:`verify`)
    and read lazily.

    Raises
    ------
    StudyError
        The folder does not exist, lacks one of the files ``qpguide run``
        writes, is of another format (the message names the file and the
        command that rebuilds it, ``qpguide run STUDY --fresh -o FOLDER``), or
        a run's record or time series is damaged or does not belong to its run.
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
        """Which code computed the runs, and when, e.g. "110 runs computed at a07be60
        (clean) on 2026-12-15 11:13 UTC" (``environment.json``)."""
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

    @cached_property
    def rows(self) -> list[dict[str, Any]]:
        """The metrics table, one dict per run in run order, with the order each run tests
        (``"order"``, :func:`qpguide.results.table.with_order`)."""
        margin = float(self.study.get("tolerances", {}).get("order_margin", ORDER_MARGIN))
        return with_order(self.folder.table(), *self.tolerances, margin)

    def verify(self) -> None:
        """Check every row of the metrics table against its record, and every time series
        a finished run kept against the SHA-256, run id and fingerprint of its record
        (a :class:`StudyError` naming the file and the fix, as in the class)."""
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
        """Time series of one run (cached), verified against its record; a
        :class:`StudyError` if it kept none or its file is missing or damaged."""
        if run_id not in self._runs:
            self._runs[run_id] = self.folder.series(run_id)
        return self._runs[run_id]

    def record(self, run_id: str) -> dict[str, Any]:
        """The verified JSON record of one run (:meth:`ResultsFolder.verified_record`)."""
        return self.folder.verified_record(run_id)

    def forget(self) -> None:
        """Drop cached time series (large studies)."""
        self._runs.clear()

    def robot(self, name: str) -> Robot:
        """The robot model as copied into the results folder (with the study's overrides);
        its ``source`` is ``models/<name>.toml``, so that no page prints a machine path."""
        robot = self.folder.robot(name)
        return dataclasses.replace(robot, source=f"models/{name}.toml")

    def robot_overrides(self, name: str) -> dict[str, Any]:
        """:meth:`qpguide.results.folder.ResultsFolder.model_overrides` of the folder."""
        return self.folder.model_overrides(name)

    def check_model_command(self, name: str) -> str:
        """The ``qpguide check-model`` command that prints the model of robot ``name``."""
        settings = "".join(f" --set {k}={json.dumps(v)}"
                           for k, v in self.robot_overrides(name).items())
        return f"check-model <results folder>/models/{name}.toml{settings}"

    def robots(self) -> list[str]:
        """Robot labels in run order."""
        return list(dict.fromkeys(r["robot"] for r in self.rows))
