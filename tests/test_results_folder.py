"""The owners of a results folder and of a design folder: what they write, they read back."""

from __future__ import annotations

import json
import pickle
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from qpguide.errors import StudyError
from qpguide.results.design import DESIGN_FORMAT, DesignFolder, is_design_folder
from qpguide.results.folder import ResultsFolder
from qpguide.results.integrity import RECORD_FORMAT, SERIES_CHECKSUM
from qpguide.results.packs import pack_files
from qpguide.results.provenance import run_provenance
from qpguide.studies import expand as expand_mod
from qpguide.studies import schema as schema_mod
from qpguide.studies.execute import RunOutcome, execute
from qpguide.studies.expand import expand, with_fingerprints
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from tests.factories import MODELS, four_run_study


def _study(tmp_path: Path) -> Path:
    """The four-run study on a copy of the Volksbot model of its own (parsed by nobody yet)."""
    model = tmp_path / "bot.toml"
    shutil.copyfile(MODELS / "volksbot.toml", model)
    text = four_run_study("owner", "four short runs").replace(
        (MODELS / "volksbot.toml").as_posix(), model.as_posix())
    path = tmp_path / "owner.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _outcomes(study_file: Path) -> list[RunOutcome]:
    specs = with_fingerprints(expand(load_study(study_file)))
    out = [execute(s) for s in specs]
    for o in out:
        o.record["provenance"] = run_provenance({"git_revision": "abc", "date": "2026-12-24"})
    return out


def test_a_study_parses_each_robot_once_and_computes_each_fingerprint_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    study_file = _study(tmp_path)
    study = load_study(study_file)  # validates the model: one parse, before the study runs
    parsed: Counter[str] = Counter()
    fingerprinted: Counter[str] = Counter()
    real_load, real_fp = schema_mod.load_robot, expand_mod._fingerprint

    def load(path: Any, **kw: Any) -> Any:
        parsed[Path(path).name] += 1
        return real_load(path, **kw)

    def fingerprint(spec: Any, read: Any) -> str:
        fingerprinted[spec.run_id] += 1
        return real_fp(spec, read)

    monkeypatch.setattr(schema_mod, "load_robot", load)
    monkeypatch.setattr(expand_mod, "_fingerprint", fingerprint)
    outcome = run_study(study, tmp_path / "out", jobs=1, progress=False)
    assert (outcome.executed, outcome.failed) == (4, 0)
    # expand, feasibility, the model copies, preflight and the four runs: one parse in all
    assert parsed == {"bot.toml": 1}
    assert fingerprinted == {s.run_id: 1 for s in expand(study)}

    # resumed: every fingerprint once more (to compare), the unchanged model not parsed again
    parsed.clear()
    fingerprinted.clear()
    again = run_study(study, tmp_path / "out", jobs=1, progress=False)
    assert (again.executed, again.skipped) == (0, 4)
    assert parsed == {}
    assert set(fingerprinted.values()) == {1}

    # an edited model file is parsed again (the memo is keyed by its content), once
    model = tmp_path / "bot.toml"
    model.write_text(model.read_text() + "\n# edited\n")
    parsed.clear()
    edited = run_study(study, tmp_path / "out", jobs=1, progress=False)
    assert (edited.executed, edited.skipped) == (4, 0)
    assert parsed == {"bot.toml": 1}


def test_a_fixed_fingerprint_travels_with_the_run_to_a_worker(tmp_path: Path) -> None:
    study_file = _study(tmp_path)
    specs = expand(load_study(study_file))
    fixed = with_fingerprints(specs)
    assert [s.fingerprint() for s in fixed] == [s.fingerprint() for s in specs]
    assert all("_fingerprint" not in s.__dict__ for s in specs)  # the originals untouched
    (tmp_path / "bot.toml").unlink()
    # unpickled (a process pool, a Dask worker), it needs no model file for its fingerprint
    moved = pickle.loads(pickle.dumps(fixed))
    assert [s.fingerprint() for s in moved] == [s.fingerprint() for s in fixed]
    assert moved == fixed
    with pytest.raises(FileNotFoundError):
        specs[0].fingerprint()


def test_what_the_owner_stores_it_reads_back_and_reuses(tmp_path: Path) -> None:
    outcomes = _outcomes(_study(tmp_path))
    folder = ResultsFolder(tmp_path / "out")
    folder.check_writable()
    folder.store(outcomes[0])
    folder.store_batch(outcomes[1:])
    runs = tmp_path / "out" / "runs"
    assert len(pack_files(runs)) == 1
    assert sorted(p.name for p in runs.glob("*.json") if p not in pack_files(runs)) == [
        f"{outcomes[0].run_id}.json"]

    reader = ResultsFolder(tmp_path / "out")
    for o in outcomes:
        rec = reader.verified_record(o.run_id)
        assert rec["format"] == RECORD_FORMAT and rec["series"] == "full"
        assert rec[SERIES_CHECKSUM] == o.record[SERIES_CHECKSUM]
        assert reader.verified_series(o.run_id) == o.npz
        sim = reader.series(o.run_id)
        assert sim.meta["run_id"] == o.run_id
        assert reader.check(o.run_id, rec["fingerprint"]) == (True, None)
        assert reader.check(o.run_id, "0" * 16) == (False, None)  # another study or robot

    # a run of the pack stored again alone: its record lives in one place only
    reader.store(outcomes[1])
    packed = json.loads(pack_files(runs)[0].read_text())["records"]
    assert outcomes[1].run_id not in packed and len(packed) == 2
    assert ResultsFolder(tmp_path / "out").verified_record(outcomes[1].run_id)["run_id"] == \
        outcomes[1].run_id

    rows = reader.table_rows([(o.run_id, {"robot": "bot", "reference": "circle"})
                              for o in outcomes], [])
    assert [r["run_id"] for r in rows] == [o.run_id for o in outcomes]
    np.testing.assert_array_equal([r["iae_position"] for r in rows],
                                  [o.record["metrics"]["iae_position"] for o in outcomes])
    env = reader.summarise([o.run_id for o in outcomes], seed=3)
    assert env["format"] == RECORD_FORMAT and env["seed"] == 3
    assert env["provenance"]["text"].startswith("4 runs computed at abc (clean)")


def test_a_run_without_a_series_is_reused_without_one(tmp_path: Path) -> None:
    o = _outcomes(_study(tmp_path))[0]
    o.record["series"], o.npz = "none", None
    folder = ResultsFolder(tmp_path / "out")
    folder.check_writable()
    folder.store(o)
    assert SERIES_CHECKSUM not in o.record
    assert not (tmp_path / "out" / "runs" / f"{o.run_id}.npz").exists()
    assert folder.check(o.run_id, o.record["fingerprint"]) == (True, None)
    with pytest.raises(StudyError, match="kept its metrics only"):
        ResultsFolder(tmp_path / "out").series(o.run_id)


def test_the_design_folder_reads_what_it_writes_and_refuses_another_format(
        tmp_path: Path) -> None:
    folder = DesignFolder(tmp_path / "design")
    doc = {"study": {"name": "tuned"}, "problems": [{"key": "sigma/position"}],
           "timing": {"wall_time": float("nan")}}
    evaluations = [{"problem": "sigma/position", "candidate": "c0", "objective": float("inf")}]
    files = folder.write(doc, evaluations, "problem,candidate\nsigma/position,c0\n")
    assert [f.name for f in files] == ["evaluations.json", "evaluations.csv", "design.json"]
    assert is_design_folder(tmp_path / "design")

    back = DesignFolder(tmp_path / "design")
    assert back.doc["format"] == DESIGN_FORMAT and back.doc["study"] == {"name": "tuned"}
    assert back.evaluations == [{**evaluations[0]}]
    assert np.isnan(back.doc["timing"]["wall_time"])
    assert back.environment == {}

    old = json.loads((tmp_path / "design" / "design.json").read_text())
    old["format"] = 1
    (tmp_path / "design" / "design.json").write_text(json.dumps(old))
    with pytest.raises(StudyError) as err:
        _ = DesignFolder(tmp_path / "design").doc
    text = str(err.value)
    assert text.startswith(f"{tmp_path / 'design' / 'design.json'}: ")
    assert "older format" in text
    assert f"`qpguide tune STUDY --fresh -o {tmp_path / 'design'}`" in text
