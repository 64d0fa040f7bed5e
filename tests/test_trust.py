"""Results folders and study files from someone else: each way they could do harm, refused.

The cases are named as in ``docs/guide/trust.md``: S (a symlink or special file leads a
write outside), D (stored bytes reused unverified), C (a failure that hides its file or its
warnings), M (unbounded work), L (names, pickles, libraries, exit codes).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import importlib
import io
import json
import os
import warnings
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from qpguide.cli import build_parser, main
from qpguide.errors import StudyError
from qpguide.reporting.results import Results
from qpguide.results import integrity
from qpguide.results.folder import ResultsFolder
from qpguide.studies import expand as expand_mod
from qpguide.studies import runner as runner_mod
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from tests import test_results_integrity as integrity_tests
from tests.factories import MODELS, study_preamble

STUDY = integrity_tests.STUDY


pristine = integrity_tests.pristine
"""A finished results folder of four runs and its study file (shared with the integrity
tests)."""
folder = integrity_tests.folder


@contextlib.contextmanager
def _writer_holds_the_lock(out: Path) -> Iterator[None]:
    """Hold ``out/.lock`` as a writer does (``flock`` LOCK_EX on its own descriptor)."""
    fd = os.open(out / ".lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        yield
    finally:
        os.close(fd)


def _resume(out: Path, study: Path, **kw: Any) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_study(load_study(study), out, progress=False, **kw)
    return [str(w.message) for w in caught]


def _records(out: Path) -> list[Path]:
    return sorted((out / "runs").glob("volksbot.*.json"))


def _sentinel(tmp_path: Path) -> Path:
    s = tmp_path / "sentinel"
    s.mkdir()
    (s / "precious.txt").write_bytes(b"fifteen bytes!\n")
    return s


# -- S: symlinks and special files --------------------------------------------------------

def test_s1_a_symlinked_lock_is_refused_and_its_target_kept(folder: tuple[Path, Path],
                                                            tmp_path: Path) -> None:
    out, study = folder
    target = _sentinel(tmp_path) / "precious.txt"
    (out / ".lock").unlink()
    (out / ".lock").symlink_to(target)
    with pytest.raises(StudyError, match=r"\.lock.*symbolic link"):
        run_study(load_study(study), out, progress=False)
    assert target.read_bytes() == b"fifteen bytes!\n"


@pytest.mark.parametrize("sub", ["runs", "models"])
def test_s2_a_symlinked_runs_or_models_folder_is_refused(tmp_path: Path, sub: str) -> None:
    study = tmp_path / "s.toml"
    study.write_text(STUDY, encoding="utf-8")
    outside = tmp_path / "outside"
    outside.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / sub).symlink_to(outside, target_is_directory=True)
    with pytest.raises(StudyError, match=f"{sub}.*symbolic link"):
        run_study(load_study(study), out, progress=False)
    assert list(outside.iterdir()) == []


def test_s3_an_mjcf_override_of_a_study_without_mujoco_is_not_copied(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("not a model at all", encoding="utf-8")
    text = STUDY.replace(
        f'robots = ["{(MODELS / "volksbot.toml").as_posix()}"]',
        f'robots = [{{ file = "{(MODELS / "volksbot.toml").as_posix()}", '
        f'set = {{ "contact.mjcf" = "{secret.as_posix()}", '
        '"contact.wheel_joints" = ["w1", "w2", "w3"] } }]')
    study = tmp_path / "s.toml"
    study.write_text(text, encoding="utf-8")
    run_study(load_study(study), tmp_path / "out", progress=False)
    for copy in (tmp_path / "out" / "models").iterdir():
        assert copy.read_bytes() != secret.read_bytes(), copy
    overrides = json.loads((tmp_path / "out/models/volksbot.overrides.json").read_text())
    assert "secret" not in json.dumps(overrides)


def test_s4_special_files_and_symlinks_are_refused_as_outputs(tmp_path: Path) -> None:
    from qpguide.util.safe_io import check_output_path

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    link = tmp_path / "link.pdf"
    link.symlink_to(tmp_path / "elsewhere.pdf")
    for bad in (Path("/dev/null"), fifo, link, tmp_path):
        with pytest.raises(StudyError, match=str(bad)):
            check_output_path(bad, "-o")
    check_output_path(tmp_path / "new.pdf", "-o")  # a new file is fine


def test_s4_report_onto_a_fifo_exits_2_and_leaves_it(folder: tuple[Path, Path],
                                                     tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out, _ = folder
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert main(["report", str(out), "-o", str(fifo)]) == 2
    assert "special file" in capsys.readouterr().err
    assert fifo.is_fifo()


# -- D: every stored byte verified --------------------------------------------------------

def _edit_metric(path: Path, run_id: str | None = None) -> None:
    data = json.loads(path.read_text())
    rec = data["records"][run_id] if run_id else data
    rec["metrics"]["iae_position"] = 0.123
    path.write_text(json.dumps(data))


def test_d1_records_carry_a_checksum_of_their_metrics_and_metadata(
        folder: tuple[Path, Path]) -> None:
    from qpguide.results.integrity import record_checksum

    out, _ = folder
    for path in _records(out):
        rec = json.loads(path.read_text())
        assert rec["record_sha256"] == record_checksum(rec)


def test_d1_an_edited_metric_is_recomputed_on_resume_and_refused_by_the_report(
        folder: tuple[Path, Path]) -> None:
    out, study = folder
    path = _records(out)[0]
    before = path.read_bytes()
    _edit_metric(path)
    with pytest.raises(StudyError, match=f"{path.name}.*checksum"):
        Results(out)
    messages = _resume(out, study)
    assert any(path.name in m and "checksum" in m for m in messages), messages
    again = json.loads(path.read_bytes())["metrics"]["iae_position"]
    assert again == json.loads(before)["metrics"]["iae_position"] != 0.123


def test_d1_an_edited_metric_in_a_pack_is_refused(folder: tuple[Path, Path]) -> None:
    out, _ = folder
    from qpguide.results.packs import pack_bytes, pack_name

    paths = _records(out)
    records = {json.loads(p.read_text())["run_id"]: json.loads(p.read_text()) for p in paths}
    pack = out / "runs" / pack_name(records)
    pack.write_bytes(pack_bytes(records))
    for p in paths:
        p.unlink()
    Results(out)  # a whole pack is read
    first = sorted(records)[0]
    _edit_metric(pack, first)
    with pytest.raises(StudyError, match="checksum"):
        Results(out)


def test_d2_a_cut_metrics_table_is_refused(folder: tuple[Path, Path]) -> None:
    out, _ = folder
    lines = (out / "metrics.csv").read_text().splitlines(keepends=True)
    (out / "metrics.csv").write_text("".join(lines[:-1]))
    with pytest.raises(StudyError, match="metrics.csv"):
        Results(out)


def test_d2_an_edited_cell_of_the_metrics_table_is_refused(folder: tuple[Path, Path]) -> None:
    out, _ = folder
    import csv

    rows = list(csv.reader(io.StringIO((out / "metrics.csv").read_text())))
    col = rows[0].index("iae_position")
    rows[1][col] = "0.5"
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    (out / "metrics.csv").write_text(buf.getvalue())
    with pytest.raises(StudyError, match="metrics.csv.*checksum"):
        Results(out)
    # the checksum in environment.json forged too: the row still differs from its record
    env = json.loads((out / "environment.json").read_text())
    env["metrics_sha256"] = hashlib.sha256((out / "metrics.csv").read_bytes()).hexdigest()
    (out / "environment.json").write_text(json.dumps(env))
    with pytest.raises(StudyError, match=r"metrics.csv: run .*iae_position is 0.5"):
        Results(out)


def _bomb(inflated: int) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("header_json.npy", b"\0" * inflated)
        z.writestr("payload.npy", b"")
    return buf.getvalue()


def test_d3_a_series_declaring_more_than_the_cap_is_refused_before_inflating(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(integrity, "MAX_SERIES_BYTES", 1 << 20)
    data = _bomb(4 << 20)
    assert len(data) < 20_000

    def no_inflate(*a: Any, **k: Any) -> Any:
        raise AssertionError("np.load called on a bomb")

    monkeypatch.setattr(integrity.np, "load", no_inflate)
    problem = integrity.series_bytes_problem(data, "r", "f", hashlib.sha256(data).hexdigest())
    assert problem is not None and "declares" in problem


def test_d3_a_payload_inflating_beyond_its_declared_shape_is_refused(
        folder: tuple[Path, Path]) -> None:
    import zlib

    out, _ = folder
    npz = sorted((out / "runs").glob("*.npz"))[0]
    with np.load(npz, allow_pickle=False) as z:
        header = json.loads(bytes(z["header_json"]).decode())
    entry = header["storage"]["arrays"]["e_r"]
    blob = zlib.compress(b"\0" * (64 << 20))
    header["storage"]["arrays"] = {"e_r": {**entry, "offset": 0, "length": len(blob)}}
    buf = io.BytesIO()
    np.savez(buf, header_json=np.frombuffer(json.dumps(header).encode(), np.uint8),
             payload=np.frombuffer(blob, np.uint8))
    from qpguide.sim.result import SimResult

    with pytest.raises(ValueError, match="more than"):
        SimResult.from_npz(io.BytesIO(buf.getvalue()))


# -- C: every failure names its file and keeps its warnings -------------------------------

@pytest.mark.parametrize("name,damage", [
    ("environment.json", b"{not json"), ("feasibility.json", b"[1, 2"),
    ("feasibility.json", b"[1, 2]"), ("feasibility.json", b"{}"),
    ("study.toml", b"name = = \n"), ("metrics.csv", None)])
def test_c1_a_damaged_file_is_named_not_an_internal_error(
        folder: tuple[Path, Path], capsys: pytest.CaptureFixture[str], name: str,
        damage: bytes | None) -> None:
    out, _ = folder
    p = out / name
    p.write_bytes(damage if damage is not None else p.read_bytes()[:150])
    assert main(["report", str(out), "-o", str(out / "r.pdf")]) == 2
    err = capsys.readouterr().err
    assert "internal error" not in err and str(p) in err, err


def test_c2_report_waits_for_no_writer_and_refuses_while_one_holds_the_lock(
        folder: tuple[Path, Path]) -> None:
    out, _ = folder
    with _writer_holds_the_lock(out):
        with pytest.raises(StudyError, match="is writing"), ResultsFolder(out).reading():
            pass
        assert main(["report", str(out), "-o", str(out / "r.pdf")]) == 2
    with ResultsFolder(out).reading():  # shared: two readers at once
        with ResultsFolder(out).reading():
            pass


def test_c3_warnings_are_printed_when_the_invocation_then_fails(
        folder: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out, study = folder
    npz = sorted((out / "runs").glob("*.npz"))[0]
    npz.write_bytes(npz.read_bytes()[:-10])

    def fail(*a: Any, **k: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(runner_mod, "preflight", fail)
    assert main(["run", str(study), "-o", str(out), "--jobs", "1", "--quiet"]) == 130
    err = capsys.readouterr().err
    assert f"warning: {npz}" in err, err


def test_c4_a_kill_during_fresh_leaves_no_damage_warning(
        folder: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    out, study = folder
    from qpguide.results import folder as folder_mod

    real = folder_mod.atomic_write
    written: list[Path] = []

    def killed_after_the_second_series(path: Any, data: bytes) -> None:
        p = Path(path)
        if p.suffix == ".json" and p.parent.name == "runs" and \
                sum(w.suffix == ".npz" for w in written) >= 2:
            raise KeyboardInterrupt
        written.append(p)
        real(p, data)

    monkeypatch.setattr(folder_mod, "atomic_write", killed_after_the_second_series)
    with pytest.raises(KeyboardInterrupt):
        _resume(out, study, fresh=True)
    monkeypatch.setattr(folder_mod, "atomic_write", real)
    assert _resume(out, study) == []


def test_c5_temporary_files_of_interrupted_writes_are_removed_on_resume(
        folder: tuple[Path, Path]) -> None:
    out, study = folder
    leftovers = [out / ".metrics.csv.123.abcdef01.tmp", out / "runs" / ".x.json.9.00ff00ff.tmp",
                 out / "models" / ".volksbot.toml.7.12345678.tmp"]
    for p in leftovers:
        p.write_bytes(b"half")
    _resume(out, study)
    assert [p for p in leftovers if p.exists()] == []


def test_c6_a_full_disk_names_the_file(folder: tuple[Path, Path],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    out, study = folder
    from qpguide.util import atomic

    real = os.fsync

    def full(fd: int) -> None:
        if ".npz." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fd)

    monkeypatch.setattr(atomic.os, "fsync", full)
    with pytest.raises(StudyError, match=r"runs/volksbot\.[^ ]*\.npz: cannot write"):
        _resume(out, study, fresh=True)


def test_c7_a_name_over_the_file_system_limit_is_refused_before_any_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace('name = "circle"', f'name = "{"c" * 250}"'),
                     encoding="utf-8")
    monkeypatch.setattr(runner_mod, "preflight", lambda *a: pytest.fail("a run started"))
    with pytest.raises(StudyError, match="255"):
        run_study(load_study(study), tmp_path / "out", progress=False)
    assert not (tmp_path / "out" / "runs").exists() or \
        list((tmp_path / "out" / "runs").iterdir()) == []


def test_c7_a_path_over_the_system_limit_is_refused_before_any_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from qpguide.results import folder as folder_mod

    study = tmp_path / "s.toml"
    study.write_text(STUDY, encoding="utf-8")
    monkeypatch.setattr(folder_mod, "PATH_MAX", len(str(tmp_path)) + 40)
    monkeypatch.setattr(runner_mod, "preflight", lambda *a: pytest.fail("a run started"))
    with pytest.raises(StudyError, match="path"):
        run_study(load_study(study), tmp_path / "out", progress=False)


# -- M: caps on the total work ------------------------------------------------------------

def _huge_study(tmp_path: Path, count: int, references: int) -> Path:
    refs = "".join(f'[[reference]]\nname = "r{i}"\ntype = "circle"\nradius = 1.0\n'
                   'speed = 0.2\n' for i in range(references))
    text = (study_preamble("huge") + '[[controller]]\nname = "sigma"\n' + refs
            + f"[random_initial]\ncount = {count}\nseed = 1\nposition_error = [0.1, 0.5]\n"
            "heading_error_deg = [0.0, 30.0]\n")
    p = tmp_path / "huge.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_m1_a_study_over_the_run_cap_is_refused_before_it_is_expanded(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    study = load_study(_huge_study(tmp_path, 10_000, 30))
    monkeypatch.setattr(expand_mod, "_runs_for", lambda *a: pytest.fail("expanded"))
    with pytest.raises(StudyError, match=r"300000 runs.*more than the 200000"):
        run_study(study, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_m1_the_count_is_the_length_of_the_expansion(tmp_path: Path) -> None:
    study = load_study(_huge_study(tmp_path, 7, 3))
    assert expand_mod.count_runs(study) == len(expand_mod.expand(study)) == 21


def test_m1_a_study_over_the_sample_cap_is_refused(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(expand_mod, "MAX_SAMPLES", 1000)
    with pytest.raises(StudyError, match=r"samples.*dt"):
        expand_mod.expand(load_study(_huge_study(tmp_path, 7, 3)))


def test_m2_a_differential_evolution_over_the_cap_is_refused_before_any_evaluation(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from qpguide.design import evaluate, tune
    from tests.test_design import write

    p = write(tmp_path, "popsize = 1000\nmaxiter = 10000")
    monkeypatch.setattr(evaluate.Evaluator, "evaluate",
                        lambda *a, **k: pytest.fail("an evaluation ran"))
    with pytest.raises(StudyError, match=r"evaluations.*at most.*popsize"):
        tune(p, tmp_path / "design")


def test_m3_a_design_under_the_cap_but_too_long_is_refused_with_the_measured_time(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from qpguide.design import evaluate, tune
    from tests.test_design import write

    tune_mod = importlib.import_module("qpguide.design.tune")  # the package names the function

    p = write(tmp_path, "popsize = 20\nmaxiter = 100")
    monkeypatch.setattr(tune_mod, "MAX_DESIGN_SECONDS", 1.0)
    monkeypatch.setattr(tune_mod, "MEASURE_ABOVE", 10)
    monkeypatch.setattr(evaluate.Evaluator, "evaluate",
                        lambda *a, **k: pytest.fail("an evaluation ran"))
    with pytest.raises(StudyError, match=r"measured.*would take about"):
        tune(p, tmp_path / "design")


# -- L: names, pickles, libraries, exit codes ---------------------------------------------

def test_l1_a_run_id_leaving_the_folder_is_refused(folder: tuple[Path, Path],
                                                   tmp_path: Path) -> None:
    out, _ = folder
    text = (out / "metrics.csv").read_text()
    first = text.splitlines()[1].split(",")[0]
    (out / "metrics.csv").write_text(text.replace(first, "../../x", 1))
    with pytest.raises(StudyError, match=r"\.\./\.\./x.*leaves"):
        Results(out)
    with pytest.raises(StudyError, match="leaves"):
        ResultsFolder(out).run_file("../x", ".json")


def test_l2_the_scheduler_help_says_dask_unpickles() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "verb")
    for verb in ("run", "tune"):
        helps = {a.dest: a.help for a in sub.choices[verb]._actions}  # type: ignore[attr-defined]
        assert "pickle" in (helps["scheduler"] or ""), verb
    page = Path(__file__).parents[1] / "docs" / "guide" / "trust.md"
    assert "pickle" in page.read_text(encoding="utf-8")


def test_l3_a_cached_library_is_loaded_only_with_its_recorded_hash(tmp_path: Path) -> None:
    from qpguide.guidance.mpc import codegen

    lib = tmp_path / "nlp-0123456789abcdef.so"
    lib.write_bytes(b"compiled")
    assert not codegen.verified_library(lib)  # no hash recorded
    codegen.record_library(lib)
    assert codegen.verified_library(lib)
    lib.write_bytes(b"replaced")
    assert not codegen.verified_library(lib)


def test_l4_a_dead_worker_has_its_own_exit_code(folder: tuple[Path, Path],
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out, study = folder
    from concurrent.futures.process import BrokenProcessPool

    class Dead:
        def submit(self, *a: Any) -> Any:
            raise BrokenProcessPool("died")

        def shutdown(self, **k: Any) -> None:
            pass

    monkeypatch.setattr(runner_mod, "_new_pool", lambda jobs: Dead())
    code = main(["run", str(study), "-o", str(out), "--jobs", "2", "--quiet", "--fresh",
                 "--no-report"])
    assert code == runner_mod.WORKER_DIED_EXIT == 3
    assert "worker" in capsys.readouterr().err


def test_l4_the_lock_message_names_both_writers(folder: tuple[Path, Path]) -> None:
    out, _ = folder
    with _writer_holds_the_lock(out), pytest.raises(StudyError, match="'qpguide tune'"), \
            ResultsFolder(out).lock():
        pass
