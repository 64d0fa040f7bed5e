"""Hostile results and design folders, given to every verb of the command line.

A folder from someone else may hold symbolic links anywhere (to files and folders
outside it), special files, run ids that leave the folder, zip bombs and edited numbers
(``docs/guide/trust.md``). Each attack builds such a folder from a real one, runs every
verb of the parser on it, and checks that nothing outside the folder was written: the
files of a sentinel folder, the targets of every planted link, keep their bytes and
modification times and no file appears there; and that the hostile input is refused with
exit status 2 where it is read.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from qpguide.cli import build_parser, main
from tests.factories import one_run_study
from tests.test_design import write as write_design_study

ONE_RUN = one_run_study("attacks", "one short run")
"""A study of one run: the verbs read and write every kind of file of its folder."""

Argv = Callable[[Path, Path, Path], list[str]]
"""The arguments of a verb, from the folder, the study file and the design study file."""


def _model(folder: Path) -> Path:
    inner = folder / "evaluations" if (folder / "evaluations").exists() else folder
    return inner / "models" / "volksbot.toml"


VERBS: dict[str, Argv] = {
    "check-model": lambda folder, study, design: ["check-model", str(_model(folder))],
    "run": lambda folder, study, design: ["run", str(study), "-o", str(folder), "--jobs", "1",
                                          "--quiet", "--report", str(folder / "report.pdf")],
    "tune": lambda folder, study, design: ["tune", str(design), "-o", str(folder), "--jobs",
                                           "1", "--quiet", "--no-report"],
    "report": lambda folder, study, design: ["report", str(folder)],
    "bench": lambda folder, study, design: ["bench", "no-such-section"],
    "schema": lambda folder, study, design: ["schema", "study"],
}
"""How each verb is given a folder (``bench`` and ``schema`` take none: they run in it)."""


def test_every_verb_of_the_parser_is_attacked() -> None:
    sub = next(a for a in build_parser()._actions if a.dest == "verb")
    assert set(sub.choices) == set(VERBS)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A finished results folder, a finished design folder and their study files."""
    tmp = tmp_path_factory.mktemp("attacks")
    study = tmp / "attacks.toml"
    study.write_text(ONE_RUN, encoding="utf-8")
    design = write_design_study(tmp, 'method = "grid"\npoints = 3')
    assert main(["run", str(study), "-o", str(tmp / "results"), "--jobs", "1", "--quiet"]) == 0
    assert main(["tune", str(design), "-o", str(tmp / "design"), "--jobs", "1",
                 "--quiet"]) == 0
    return {"study": study, "design_study": design, "results": tmp / "results",
            "design": tmp / "design"}


def _snapshot(root: Path) -> dict[str, tuple[str, int] | None]:
    """Every entry under ``root``: the SHA-256 and mtime of a file, ``None`` for a folder."""
    out: dict[str, tuple[str, int] | None] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = None
        for f in filenames:
            p = Path(dirpath) / f
            out[os.path.relpath(p, root)] = (hashlib.sha256(p.read_bytes()).hexdigest(),
                                             p.stat().st_mtime_ns)
    return out


def _plant_link(folder: Path, entry: str, sentinel: Path) -> None:
    """Replace ``folder/entry`` by a link to a copy of it in ``sentinel`` (a file outside
    that looks right: the same bytes), or to an empty file if it did not exist."""
    p = folder / entry
    target = sentinel / entry.replace("/", "__")
    if p.is_dir() and not p.is_symlink():
        shutil.copytree(p, target)
        shutil.rmtree(p)
    elif p.exists():
        shutil.copyfile(p, target)
        p.unlink()
    else:
        target.write_bytes(b"")
        p.parent.mkdir(parents=True, exist_ok=True)
    p.symlink_to(target, target_is_directory=target.is_dir())


@pytest.fixture
def no_hang() -> Iterator[None]:
    """Fail, rather than hang, if a verb blocks on a planted FIFO."""
    def fail(signum: int, frame: object) -> None:
        raise TimeoutError("a verb blocked on a special file")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(120)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _attack(build: Callable[[Path], Path], tmp_path: Path, pristine: dict[str, Path],
            sentinel: Path, monkeypatch: pytest.MonkeyPatch,
            capsys: pytest.CaptureFixture[str]) -> dict[str, int]:
    """Run every verb on a hostile folder of its own, made by ``build(place)``; the exit
    status of each. The sentinel folder is unchanged after each."""
    codes = {}
    for verb, argv in VERBS.items():
        folder = build(tmp_path / f"for-{verb}")
        before = _snapshot(sentinel)
        monkeypatch.chdir(folder)
        try:
            codes[verb] = main(argv(folder, pristine["study"], pristine["design_study"]))
        except SystemExit as exc:  # argparse
            codes[verb] = int(exc.code or 0)
        capsys.readouterr()
        assert _snapshot(sentinel) == before, f"{verb} changed the sentinel folder"
    return codes


def _results_entries() -> list[str]:
    """Every file and folder of a results folder, and names it could hold (``RECORD``,
    ``SERIES``: the first run's record and series, :func:`_resolve`)."""
    return ["study.toml", "environment.json", "feasibility.json", "metrics.csv",
            "metrics.parquet", "timing.json", ".lock", "runs", "models", "models/volksbot.toml",
            "models/volksbot.overrides.json", "runs/RECORD", "runs/SERIES", "report.pdf",
            "runs/batch-0123456789abcdef.json", ".metrics.csv.1.0123abcd.tmp"]


def _design_entries() -> list[str]:
    """Every file and folder of a design folder, as :func:`_results_entries`."""
    return ["design.json", "evaluations.json", "evaluations.csv", "evaluations", "tuned",
            "tuned/deadbeat_sigma_position.toml", "report.pdf", "evaluations/.lock",
            "evaluations/runs", "evaluations/models", "evaluations/metrics.csv",
            "evaluations/environment.json", "evaluations/runs/RECORD"]


def _resolve(folder: Path, entry: str) -> str:
    inner = folder / "evaluations" if entry.startswith("evaluations/") else folder
    prefix = "evaluations/" if entry.startswith("evaluations/") else ""
    if entry.endswith("runs/RECORD"):
        name = sorted(p.name for p in (inner / "runs").glob("*.json")
                      if not p.name.startswith("batch-"))[0]
        return f"{prefix}runs/{name}"
    if entry.endswith("runs/SERIES"):
        name = sorted((inner / "runs").glob("*.npz"))[0].name
        return f"{prefix}runs/{name}"
    return entry


@pytest.mark.parametrize("kind,entry", [("results", e) for e in _results_entries()]
                         + [("design", e) for e in _design_entries()])
def test_a_link_planted_anywhere_leads_no_verb_outside_the_folder(
        pristine: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], kind: str, entry: str) -> None:
    sentinel = tmp_path / "sentinel"
    sentinel.mkdir()
    (sentinel / "precious.txt").write_bytes(b"fifteen bytes!\n")

    def build(place: Path) -> Path:
        folder = place / kind
        shutil.copytree(pristine[kind], folder, symlinks=True)
        target = sentinel / place.name
        target.mkdir()
        _plant_link(folder, _resolve(folder, entry), target)
        return folder

    codes = _attack(build, tmp_path, pristine, sentinel, monkeypatch, capsys)
    assert codes["bench"] == 2
    # the report reads the whole folder: a link to a file it reads is refused
    if entry not in ("metrics.parquet", ".metrics.csv.1.0123abcd.tmp", "timing.json",
                     "runs/batch-0123456789abcdef.json", "tuned",
                     "tuned/deadbeat_sigma_position.toml", "evaluations.csv",
                     "evaluations/runs/RECORD", "evaluations/metrics.csv",
                     "evaluations/environment.json", "report.pdf"):
        assert codes["report"] == 2, (entry, codes)


def _forge_table(folder: Path, edit: Callable[[str], str]) -> None:
    """Edit ``metrics.csv`` and recompute the checksum ``environment.json`` keeps, as a
    careful forger would."""
    table = folder / "metrics.csv"
    table.write_text(edit(table.read_text()))
    env = json.loads((folder / "environment.json").read_text())
    env["metrics_sha256"] = hashlib.sha256(table.read_bytes()).hexdigest()
    (folder / "environment.json").write_text(json.dumps(env))


def test_a_run_id_leaving_the_folder_reads_nothing_outside(
        pristine: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    sentinel = tmp_path / "sentinel"
    sentinel.mkdir()

    def build(place: Path) -> Path:
        folder = place / "results"
        shutil.copytree(pristine["results"], folder)
        first = sorted((folder / "runs").glob("volksbot.*.json"))[0]
        shutil.copyfile(first, sentinel / f"{place.name}.json")  # a record that would parse
        up = os.path.relpath(sentinel, folder / "runs")
        _forge_table(folder, lambda t: t.replace(first.stem, f"{up}/{place.name}", 1))
        return folder

    codes = _attack(build, tmp_path, pristine, sentinel, monkeypatch, capsys)
    assert codes["report"] == 2


@pytest.mark.parametrize("entry", ["metrics.csv", "environment.json", "runs/RECORD",
                                   "runs/SERIES", ".lock", "report.pdf"])
def test_a_fifo_planted_in_the_folder_blocks_no_verb(
        pristine: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], no_hang: None, entry: str) -> None:
    sentinel = tmp_path / "sentinel"
    sentinel.mkdir()

    def build(place: Path) -> Path:
        folder = place / "results"
        shutil.copytree(pristine["results"], folder)
        p = folder / _resolve(folder, entry)
        p.unlink(missing_ok=True)
        os.mkfifo(p)
        return folder

    codes = _attack(build, tmp_path, pristine, sentinel, monkeypatch, capsys)
    assert codes["report"] == 2


def test_a_zip_bomb_with_forged_checksums_is_refused(
        pristine: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import zipfile

    from qpguide.results import integrity

    monkeypatch.setattr(integrity, "MAX_SERIES_BYTES", 8 << 20)
    folder = tmp_path / "results"
    shutil.copytree(pristine["results"], folder)
    npz = sorted((folder / "runs").glob("*.npz"))[0]
    with zipfile.ZipFile(npz, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("header_json.npy", b"\0" * (64 << 20))
        z.writestr("payload.npy", b"")
    assert npz.stat().st_size < 200_000
    rec_path = npz.with_suffix(".json")
    rec = json.loads(rec_path.read_text())
    rec["series_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    rec["record_sha256"] = integrity.record_checksum(rec)
    rec_path.write_text(json.dumps(rec))
    assert main(["report", str(folder)]) == 2
    assert "declares" in capsys.readouterr().err
    assert main(["run", str(pristine["study"]), "-o", str(folder), "--jobs", "1", "--quiet",
                 "--no-report"]) == 0  # the run is computed again
    assert main(["report", str(folder)]) == 0


def test_an_edited_metric_is_refused_by_the_report_and_recomputed_by_run(
        pristine: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "results"
    shutil.copytree(pristine["results"], folder)
    rec_path = sorted((folder / "runs").glob("volksbot.*.json"))[0]
    rec = json.loads(rec_path.read_text())
    rec["metrics"]["iae_position"] = 0.0
    rec_path.write_text(json.dumps(rec))
    assert main(["report", str(folder)]) == 2
    assert str(rec_path) in capsys.readouterr().err
    assert main(["run", str(pristine["study"]), "-o", str(folder), "--jobs", "1",
                 "--quiet", "--no-report"]) == 0
    assert f"warning: {rec_path}" in capsys.readouterr().err
    assert main(["report", str(folder)]) == 0


@pytest.mark.parametrize("kind", ["results", "design"])
def test_the_attacks_cover_every_file_the_folders_hold(pristine: dict[str, Path],
                                                       kind: str) -> None:
    entries = set(_results_entries() if kind == "results" else _design_entries())
    if kind == "design":  # the evaluations are a results folder
        entries |= {f"evaluations/{e}" for e in _results_entries()}
    for p in pristine[kind].rglob("*"):
        rel = str(p.relative_to(pristine[kind]))
        rel = rel.rsplit("/", 1)
        head = rel[0] if len(rel) == 2 else ""
        name = rel[-1]
        if head.endswith("runs") and not name.startswith("batch-"):
            name = "RECORD" if name.endswith(".json") else "SERIES"
        assert (f"{head}/{name}" if head else name) in entries, p
