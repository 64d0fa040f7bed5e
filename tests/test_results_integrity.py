"""A damaged results folder: resume recomputes exactly the damaged runs, the report refuses it."""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import pytest

from qpguide.errors import StudyError
from qpguide.reporting import write_report
from qpguide.reporting.results import Results
from qpguide.results.integrity import record_checksum
from qpguide.results.packs import PACK_FORMAT, pack_name
from qpguide.sim.result import SimResult
from qpguide.studies import runner as runner_mod
from qpguide.studies.expand import expand
from qpguide.studies.runner import StudyOutcome, run_study
from qpguide.studies.schema import load_study
from tests.factories import WALL_TIME_COLUMNS, four_run_study, read_csv

STUDY = four_run_study("integrity", "four short runs")


def _comparable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
             for k, v in r.items() if k not in WALL_TIME_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A finished results folder (copied by each test) and its study file."""
    tmp = tmp_path_factory.mktemp("integrity")
    study = tmp / "integrity.toml"
    study.write_text(STUDY, encoding="utf-8")
    out = run_study(load_study(study), tmp / "out", progress=False)
    assert (out.executed, out.failed) == (4, 0)
    return tmp / "out", study


@pytest.fixture
def folder(pristine: tuple[Path, Path], tmp_path: Path) -> tuple[Path, Path]:
    out = tmp_path / "out"
    shutil.copytree(pristine[0], out)
    return out, pristine[1]


def _npz(out: Path) -> list[Path]:
    return sorted((out / "runs").glob("*.npz"))


def _resume(out: Path, study: Path) -> tuple[StudyOutcome, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcome = run_study(load_study(study), out, progress=False)
    return outcome, [str(w.message) for w in caught]


def _table(out: Path) -> list[dict[str, Any]]:
    return _comparable(read_csv(out / "metrics.csv"))


def test_records_keep_the_checksum_and_series_the_run_id_and_fingerprint(
        folder: tuple[Path, Path]) -> None:
    out, _ = folder
    import hashlib

    for npz in _npz(out):
        rec = json.loads(npz.with_suffix(".json").read_text())
        assert rec["series_sha256"] == hashlib.sha256(npz.read_bytes()).hexdigest()
        meta = SimResult.from_npz(npz).meta
        assert meta["run_id"] == rec["run_id"] == npz.stem
        assert meta["fingerprint"] == rec["fingerprint"]
    # the report reads the series through the same checks
    first = _npz(out)[0]
    own = json.loads(first.with_suffix(".json").read_text())
    assert Results(out).run(first.stem).meta["fingerprint"] == own["fingerprint"]


def test_a_truncated_series_is_refused_by_the_report_and_recomputed_on_resume(
        folder: tuple[Path, Path], tmp_path: Path) -> None:
    out, study = folder
    before = _table(out)
    victim = _npz(out)[1]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    with pytest.raises(StudyError) as err:
        write_report(out, tmp_path / "r.pdf")
    assert str(victim) in str(err.value) and "qpguide run STUDY -o" in str(err.value)
    assert not (tmp_path / "r.pdf").exists()
    with pytest.raises(ValueError, match="not a readable SimResult file"):
        SimResult.from_npz(victim)
    outcome, messages = _resume(out, study)
    assert (outcome.executed, outcome.skipped) == (1, 3)
    assert any(str(victim) in m for m in messages)
    assert _comparable(outcome.rows) == before == _table(out)
    assert victim.read_bytes() != data[: len(data) // 2]
    Results(out)  # verified again
    # a changed study reruns every run, without a warning about damage
    changed = tmp_path / "changed.toml"
    changed.write_text(STUDY.replace("duration = 1.0", "duration = 0.8"), encoding="utf-8")
    outcome, messages = _resume(out, changed)
    assert outcome.executed == 4
    assert not any("computing the run again" in m for m in messages)


def test_another_runs_series_copied_over_is_detected(folder: tuple[Path, Path]) -> None:
    out, study = folder
    before = _table(out)
    a, b = _npz(out)[:2]
    original = b.read_bytes()
    shutil.copyfile(a, b)
    with pytest.raises(StudyError, match="checksum") as err:
        Results(out)
    assert str(b) in str(err.value)
    outcome, messages = _resume(out, study)
    assert (outcome.executed, outcome.skipped) == (1, 3)
    assert any(str(b) in m for m in messages)
    assert _table(out) == before
    assert SimResult.from_npz(b).meta["run_id"] == b.stem
    assert len(original) > 0


def test_a_copied_series_is_detected_by_run_id_when_the_checksum_is_copied_too(
        folder: tuple[Path, Path]) -> None:
    out, study = folder
    a, b = _npz(out)[:2]
    shutil.copyfile(a, b)
    rec_b = b.with_suffix(".json")
    rec = json.loads(rec_b.read_text())
    rec["series_sha256"] = json.loads(a.with_suffix(".json").read_text())["series_sha256"]
    rec["record_sha256"] = record_checksum(rec)  # a careful forger signs the record too
    rec_b.write_text(json.dumps(rec))
    with pytest.raises(StudyError, match=f"time series of run '{a.stem}'"):
        Results(out)
    outcome, _ = _resume(out, study)
    assert (outcome.executed, outcome.skipped) == (1, 3)


@pytest.mark.parametrize("damage", ["garbage", "missing_keys", "wrong_type", "fingerprint",
                                    "not_an_object"])
def test_a_damaged_record_is_rerun_with_a_warning(folder: tuple[Path, Path], tmp_path: Path,
                                                  damage: str) -> None:
    out, study = folder
    before = _table(out)
    victim = _npz(out)[2].with_suffix(".json")
    rec = json.loads(victim.read_text())
    if damage == "garbage":
        victim.write_bytes(b"{\"run_id\": \x00\xff garbage")
    elif damage == "missing_keys":
        del rec["metrics"], rec["status"]
        victim.write_text(json.dumps(rec))
    elif damage == "wrong_type":
        rec["metrics"] = "fast"
        victim.write_text(json.dumps(rec))
    elif damage == "fingerprint":
        rec["fingerprint"] = "0123456789abcdef"
        victim.write_text(json.dumps(rec))
    else:
        victim.write_text("[1, 2, 3]")
    with pytest.raises(StudyError) as err:
        write_report(out, tmp_path / "r.pdf")
    assert str(victim) in str(err.value) or str(victim.with_suffix(".npz")) in str(err.value)
    outcome, messages = _resume(out, study)
    assert (outcome.executed, outcome.skipped) == (1, 3)
    assert any(str(victim) in m and "computing the run again" in m for m in messages), messages
    assert _table(out) == before
    Results(out)


def _no_run(spec: Any) -> Any:
    raise AssertionError("a run started")


def test_an_output_path_that_is_a_file_fails_before_any_run(
        tmp_path: Path, pristine: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner_mod, "execute_work", _no_run)
    study = load_study(pristine[1])
    a_file = tmp_path / "results.txt"
    a_file.write_text("not a folder")
    with pytest.raises(StudyError, match="in the way") as err:
        run_study(study, a_file, progress=False)
    assert str(a_file) in str(err.value)
    assert a_file.read_text() == "not a folder"

    below = a_file / "out"  # a file in the way of a parent folder
    with pytest.raises(StudyError) as err:
        run_study(study, below, progress=False)
    assert str(a_file) in str(err.value)

    out = tmp_path / "out"
    out.mkdir()
    (out / "runs").write_text("")
    with pytest.raises(StudyError, match="in the way") as err:
        run_study(study, out, progress=False)
    assert str(out / "runs") in str(err.value)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes to read-only folders")
def test_a_read_only_folder_fails_before_any_run(
        tmp_path: Path, pristine: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner_mod, "execute_work", _no_run)
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        with pytest.raises(StudyError, match="cannot") as err:
            run_study(load_study(pristine[1]), out, progress=False)
        assert str(out) in str(err.value)
    finally:
        out.chmod(0o755)


def test_a_full_disk_fails_before_any_run(tmp_path: Path, pristine: tuple[Path, Path],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from qpguide.results import folder as folder_mod

    real_open = os.open

    def full(path: Any, flags: int, mode: int = 0o777) -> int:
        if ".probe." in str(path):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, flags, mode)

    monkeypatch.setattr(runner_mod, "execute_work", _no_run)
    monkeypatch.setattr(folder_mod.os, "open", full)
    out = tmp_path / "out"
    with pytest.raises(StudyError, match="No space left") as err:
        run_study(load_study(pristine[1]), out, progress=False)
    assert str(out) in str(err.value)
    assert not list(out.rglob("*.probe.*"))


def _make_old(out: Path) -> None:
    """The folder as the first format wrote it: records without a format number or a
    checksum, series without a fingerprint, environment.json without a format number."""
    for npz in _npz(out):
        rec_path = npz.with_suffix(".json")
        rec = json.loads(rec_path.read_text())
        del rec["series_sha256"], rec["format"]
        rec_path.write_text(json.dumps(rec, indent=2) + "\n")
        sim = SimResult.from_npz(npz)
        del sim.meta["fingerprint"]
        buf = io.BytesIO()
        sim.to_npz(buf, compact=True)
        npz.write_bytes(buf.getvalue())
    env = json.loads((out / "environment.json").read_text())
    del env["format"]
    (out / "environment.json").write_text(json.dumps(env))


def _rebuild_message(err: pytest.ExceptionInfo[StudyError], path: Path, out: Path) -> None:
    text = str(err.value)
    assert text.startswith(f"{path}: ")
    assert "older format" in text
    assert f"`qpguide run STUDY --fresh -o {out}`" in text


def _refused_by_report_and_resume(out: Path, study: Path, path: Path,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The report and a resume (which computes nothing) both refuse ``out`` naming ``path``."""
    with pytest.raises(StudyError) as err:
        Results(out)
    _rebuild_message(err, path, out)
    monkeypatch.setattr(runner_mod, "execute_work", _no_run)
    with pytest.raises(StudyError) as err:
        run_study(load_study(study), out, progress=False)
    _rebuild_message(err, path, out)


def test_a_folder_of_the_older_format_is_refused_and_rebuilt_with_fresh(
        folder: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    out, study = folder
    before = _table(out)
    _make_old(out)
    with pytest.raises(StudyError) as err:
        Results(out)
    _rebuild_message(err, out / "environment.json", out)
    monkeypatch.setattr(runner_mod, "execute_work", _no_run)
    with pytest.raises(StudyError) as err:
        run_study(load_study(study), out, progress=False)
    first = expand(load_study(study))[0].run_id  # the runs are checked in run order
    _rebuild_message(err, out / "runs" / f"{first}.json", out)
    monkeypatch.undo()
    outcome = run_study(load_study(study), out, progress=False, fresh=True)
    assert (outcome.executed, outcome.skipped) == (4, 0)
    assert _table(out) == before
    Results(out)


def test_a_record_of_the_older_format_is_refused_by_the_report_and_the_resume(
        folder: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    out, study = folder
    victim = sorted((out / "runs").glob("*.json"))[2]
    rec = json.loads(victim.read_text())
    rec["format"] = 1
    victim.write_text(json.dumps(rec))
    _refused_by_report_and_resume(out, study, victim, monkeypatch)


def test_a_plain_format_series_is_refused_before_it_is_decoded(
        folder: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    out, study = folder
    npz = _npz(out)[1]
    SimResult.from_npz(npz).to_npz(npz)  # the plain format, as the first results folders kept
    rec_path = npz.with_suffix(".json")
    rec = json.loads(rec_path.read_text())
    rec["series_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    rec["record_sha256"] = record_checksum(rec)
    rec_path.write_text(json.dumps(rec))

    def undecodable(*args: Any, **kwargs: Any) -> SimResult:
        raise AssertionError("an unverified series was decoded")

    monkeypatch.setattr(SimResult, "from_npz", undecodable)
    _refused_by_report_and_resume(out, study, npz, monkeypatch)


def test_a_record_without_its_checksum_is_never_read_unchecked(
        folder: tuple[Path, Path]) -> None:
    out, study = folder
    before = _table(out)
    victim = _npz(out)[0].with_suffix(".json")
    rec = json.loads(victim.read_text())
    del rec["series_sha256"]
    victim.write_text(json.dumps(rec))
    with pytest.raises(StudyError, match="lacks the checksum of its time series") as err:
        Results(out)
    assert str(victim) in str(err.value)
    outcome, messages = _resume(out, study)
    assert (outcome.executed, outcome.skipped) == (1, 3)
    assert any(str(victim) in m and "computing the run again" in m for m in messages)
    assert _table(out) == before
    Results(out)


def test_a_pack_of_the_older_format_is_refused(folder: tuple[Path, Path]) -> None:
    out, _ = folder
    records = {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}
    for p in (out / "runs").glob("*.json"):
        p.unlink()
    pack = out / "runs" / pack_name(records)
    pack.write_text(json.dumps({"format": PACK_FORMAT, "version": 1, "records": records}))
    with pytest.raises(StudyError) as err:
        Results(out)
    _rebuild_message(err, pack, out)


def test_a_folder_without_the_overrides_of_its_models_is_refused(
        folder: tuple[Path, Path]) -> None:
    out, _ = folder
    extra = out / "models" / "volksbot.overrides.json"
    extra.unlink()
    with pytest.raises(StudyError) as err:
        Results(out).robot("volksbot")
    _rebuild_message(err, extra, out)
