"""The design folder of ``qpguide tune``: its one writer and reader, :class:`DesignFolder`.

Layout::

    <design>/design.json         the design: objective, constraints, optimiser, timing,
                                 and per problem its best design, baseline, convergence,
                                 Pareto front, sensitivity sweeps and the metrics of the
                                 best and the baseline design on every scenario
    <design>/evaluations.json    every evaluation: problem, candidate id, role (the phase
                                 that asked for it first: baseline, search, pareto or
                                 sensitivity), batch,
                                 values, objective, second objective, feasibility,
                                 violation per constraint, failing scenarios
    <design>/evaluations.csv     the same, one row per evaluation (a column per variable)
    <design>/tuned/<study>_<label>_<priority>.toml
                                 a study file that runs the best design of a problem
    <design>/evaluations/        a results folder (:class:`~qpguide.results.folder.ResultsFolder`)
                                 holding every run of every candidate, <candidate>.<run id>
    <design>/report.pdf          the report (qpguide report <design>)

Every file is written atomically (not at all when its bytes would not change),
``design.json`` last: it marks the folder complete.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path
from typing import Any

from qpguide.errors import StudyError
from qpguide.results.folder import MAX_FILE_BYTES, ResultsFolder
from qpguide.results.integrity import format_problem
from qpguide.util.atomic import update_file
from qpguide.util.jsonable import jsonable
from qpguide.util.safe_io import check_no_link, read_bytes

__all__ = ["DesignFolder", "is_design_folder", "DESIGN_KIND", "DESIGN_FORMAT",
           "EVALUATIONS_FOLDER"]

DESIGN_KIND = "qpguide-design"
"""``design.json["kind"]``: how ``qpguide report`` tells a design folder from a study's."""

DESIGN_FORMAT = 2
"""``design.json["format"]``: a folder of another format is refused."""

EVALUATIONS_FOLDER = "evaluations"

Doc = dict[str, Any]


def is_design_folder(folder: str | Path) -> bool:
    """Whether ``folder`` holds a ``design.json`` of ``qpguide tune``."""
    p = Path(folder) / "design.json"
    if p.is_symlink() or not p.is_file():
        return False
    try:
        return json.loads(read_bytes(p, MAX_FILE_BYTES, "design.json")).get("kind") == DESIGN_KIND
    except (OSError, ValueError, AttributeError, StudyError):
        return False


class DesignFolder:
    """A design folder: written by ``qpguide tune``, read by its report."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        for sub in (EVALUATIONS_FOLDER, "tuned"):
            check_no_link(self.root / sub, self.root, f"{sub}/ folder")
        self.evaluations_folder = ResultsFolder(self.root / EVALUATIONS_FOLDER)
        self.evaluations_folder.check_links()

    # -- writing ---------------------------------------------------------------------------

    def write(self, doc: Doc, evaluations: list[Doc], evaluations_csv: str) -> list[Path]:
        """Write ``evaluations.json``, ``evaluations.csv`` and then ``design.json`` (``doc``
        with ``"kind"`` and ``"format"``); the files."""
        files = [self.root / "evaluations.json", self.root / "evaluations.csv",
                 self.root / "design.json"]
        update_file(files[0], _json(evaluations))
        update_file(files[1], evaluations_csv.encode())
        update_file(files[2], _json({"kind": DESIGN_KIND, "format": DESIGN_FORMAT, **doc}))
        return files

    # -- reading ---------------------------------------------------------------------------

    def _read(self, name: str) -> Any:
        p = self.root / name
        try:
            return json.loads(read_bytes(p, MAX_FILE_BYTES, name))
        except FileNotFoundError:
            raise StudyError(f"{p}: missing (rerun 'qpguide tune' on the study to write "
                             "it)") from None
        except (OSError, ValueError) as exc:
            raise StudyError(f"{p}: cannot be read ({exc}); rerun 'qpguide tune' on the "
                             "study (the stored runs are reused)") from None

    @cached_property
    def doc(self) -> Doc:
        """``design.json``; a :class:`StudyError` naming it if the folder is not a design
        folder, it does not parse or is of another format."""
        if not is_design_folder(self.root):
            raise StudyError(f"{self.root}: not a design folder (no design.json of 'qpguide "
                             "tune'; run 'qpguide tune STUDY.toml' first)")
        doc: Doc = self._read("design.json")
        problem = format_problem(doc.get("format"), DESIGN_FORMAT, "a design folder")
        if problem is not None:
            raise StudyError(f"{self.root / 'design.json'}: {problem}; this qpguide reads no "
                             "design of another format: rebuild the folder with `qpguide "
                             f"tune STUDY --fresh -o {self.root}` (STUDY: the study file of "
                             "this design)")
        return doc

    @cached_property
    def evaluations(self) -> list[Doc]:
        """``evaluations.json``: every evaluation, in order."""
        evals = self._read("evaluations.json")
        return list(evals) if isinstance(evals, list) else []

    @cached_property
    def environment(self) -> Doc:
        """``environment.json`` of the evaluations' results folder, or ``{}``."""
        return self.evaluations_folder.environment() or {}


def _json(obj: Any) -> bytes:
    return (json.dumps(jsonable(obj), indent=1) + "\n").encode()
