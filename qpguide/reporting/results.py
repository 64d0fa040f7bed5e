"""Reading a results folder written by ``qpguide run``: data only.

The report is built from these files and nothing else (no controller, no
simulator): the metrics table, the per-run time series, the study file as
run, the environment record and the copies of the robot model files.
"""

from __future__ import annotations

import json
import tomllib
from functools import cached_property
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.metrics import HEADING_TOL, ORDER_MARGIN, POSITION_TOL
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
        The folder does not exist or lacks one of the files ``qpguide run`` writes.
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

    def run(self, run_id: str) -> SimResult:
        """Time series of one run (cached)."""
        if run_id not in self._runs:
            self._runs[run_id] = SimResult.from_npz(self.root / "runs" / f"{run_id}.npz")
        return self._runs[run_id]

    def record(self, run_id: str) -> dict[str, Any]:
        """The JSON record of one run (``runs/<id>.json``)."""
        rec: dict[str, Any] = self._json(f"runs/{run_id}.json")
        return rec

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
