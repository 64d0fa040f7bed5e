"""The compact time-series format and the provenance of a results folder."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpguide
from qpguide.errors import StudyError
from qpguide.metrics import compute_metrics
from qpguide.reporting.results import Results
from qpguide.sim.result import SimResult
from qpguide.sim.simulate import simulate
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from qpguide.util import provenance
from tests.factories import four_run_study

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
POSE0 = (-1.0, -1.0, math.pi / 2)

# ---------------------------------------------------------------- compact time series

EXACT = ("t", "e_r", "e_phi", "qdot_max", "saturated")
"""Bit-exact in the compact format (the metrics and the report threshold them)."""
FIXED = ("pose", "ref_r", "ref_rdot", "ref_phi", "ref_phidot", "qdot_cmd", "qdot", "twist")
"""Float32's precision at each column's largest magnitude, rounded toward zero."""
REPORT_USES = ("t", "pose", "ref_r", "e_r", "e_phi", "qdot_cmd", "qdot", "qdot_max", "weights",
               "capacities")
"""What qpguide.reporting draws from a SimResult (timeseries.py, scenario_pages.py)."""


def _round_trip(res: SimResult, tmp_path: Path) -> tuple[SimResult, int]:
    path = tmp_path / "r.npz"
    res.to_npz(path, compact=True)
    return SimResult.from_npz(path), path.stat().st_size


def _check_compact(res: SimResult, back: SimResult) -> None:
    assert set(REPORT_USES) <= set(EXACT) | set(FIXED) | {"weights", "capacities"}
    for k in res.ARRAYS:
        a, b = getattr(res, k), getattr(back, k)
        assert a.shape == b.shape and a.dtype == b.dtype, k
        if k in EXACT:
            np.testing.assert_array_equal(b, a, err_msg=k)
        elif k in ("weights", "capacities"):
            np.testing.assert_array_equal(np.isnan(b), np.isnan(a), err_msg=k)
            np.testing.assert_array_equal(b == 0, a == 0, err_msg=k)
            np.testing.assert_array_equal(b > 0, a > 0, err_msg=k)
            ok = np.isfinite(a)
            assert np.all(np.abs(b[ok] - a[ok]) <= 2.0**-24 * np.abs(a[ok])), k
        elif k == "solve_time":
            assert np.max(np.abs(b - a)) <= 0.5e-9 + 1e-18
        else:
            assert k in FIXED, k
            _check_fixed(k, a, b)
    assert set(back.signals) == set(res.signals)
    for k, a in res.signals.items():
        _check_fixed(k, a, back.signals[k])
    assert json.dumps(back.meta) == json.dumps(res.meta)  # (NaN and tuples in plant options)
    assert back.task_names == res.task_names
    assert back.fallbacks == res.fallbacks
    # the metrics that come from the exact series are the same from the file
    m, mb = compute_metrics(res).as_dict(), compute_metrics(back).as_dict()
    for k in ("settle_position", "settle_heading", "first", "iae_position", "iae_heading",
              "peak_e_r", "peak_e_phi", "final_e_r", "final_e_phi", "saturated_fraction"):
        assert m[k] == mb[k] or (math.isnan(m[k]) and math.isnan(mb[k])), k


def _check_fixed(k: str, a: np.ndarray, b: np.ndarray) -> None:
    a2, b2 = a.reshape(a.shape[0], -1), b.reshape(b.shape[0], -1)
    assert a.shape == b.shape, k
    if not np.all(np.isfinite(a2)):
        np.testing.assert_array_equal(np.isfinite(b2), np.isfinite(a2), err_msg=k)
        return
    peak = np.max(np.abs(a2), axis=0)
    assert np.all(np.abs(b2 - a2) <= 2.0**-23 * peak), k
    assert np.all(np.abs(b2) <= np.abs(a2)), k  # toward zero: bounds still hold


@pytest.mark.parametrize("law", ["clip", "sigma"])
def test_compact_round_trip_kinematic(law: str, tmp_path: Path) -> None:
    robot = qpguide.load_robot(MODELS / "volksbot.toml")
    ref = qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)
    res = simulate(robot, qpguide.make_controller(law, robot), ref, POSE0, 6.0, 0.01)
    if law == "sigma":  # a law with weights and capacities (no NaN)
        assert np.all(np.isfinite(res.weights)) and np.all(np.isfinite(res.capacities))
        assert np.any(res.weights == 0) or np.any(res.weights < 1)
    else:
        assert np.all(np.isnan(res.weights))
    back, size = _round_trip(res, tmp_path)
    _check_compact(res, back)
    assert np.max(np.abs(back.qdot_cmd) / back.qdot_max) <= 1.0  # the bound still holds
    plain = tmp_path / "plain.npz"
    res.to_npz(plain)
    assert size * 5 < plain.stat().st_size


def test_compact_round_trip_dynamic_with_signals(tmp_path: Path) -> None:
    robot = qpguide.load_robot(MODELS / "volksbot.toml")
    ref = qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)
    res = simulate(robot, qpguide.make_controller("sigma", robot), ref, POSE0, 1.0, 0.01,
                   plant="dynamic", lowlevel="pid")
    assert res.signals
    back, _ = _round_trip(res, tmp_path)
    _check_compact(res, back)
    assert back.meta["traction_peak"] == res.meta["traction_peak"]


def test_non_finite_values_and_file_objects(tmp_path: Path) -> None:
    robot = qpguide.load_robot(MODELS / "volksbot.toml")
    ref = qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)
    res = simulate(robot, qpguide.make_controller("sigma", robot), ref, POSE0, 0.5, 0.01)
    res.signals["odd"] = np.array([0.0, 1.0, np.nan, np.inf, -2.0, 1e-300] * 10)
    res.capacities[3, 1] = 1e-60  # float32 would make it 0: kept in float64
    buf = io.BytesIO()
    res.to_npz(buf, compact=True)
    buf.seek(0)
    back = SimResult.from_npz(buf)
    np.testing.assert_array_equal(back.capacities, res.capacities)
    odd = back.signals["odd"]
    np.testing.assert_array_equal(np.isnan(odd), np.isnan(res.signals["odd"]))
    assert odd[3] == np.inf and odd[4] == -2.0


@pytest.mark.parametrize(("version", "word"), [(1, "older"), (3, "newer")])
def test_a_compact_file_of_another_version_is_refused_by_name(
        tmp_path: Path, version: int, word: str) -> None:
    robot = qpguide.load_robot(MODELS / "volksbot.toml")
    ref = qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)
    res = simulate(robot, qpguide.make_controller("sigma", robot), ref, POSE0, 0.2, 0.01)
    buf = io.BytesIO()
    res.to_npz(buf, compact=True)
    buf.seek(0)
    with np.load(buf) as z:
        header = json.loads(bytes(z["header_json"]).decode())
        payload = z["payload"]
    header["storage"]["format"] = version
    path = tmp_path / "other.npz"
    with open(path, "wb") as f:
        np.savez(f, header_json=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
                 payload=payload)
    with pytest.raises(ValueError, match=f"of format {version}, {word} than this qpguide's 2"
                       ) as err:
        SimResult.from_npz(path)
    assert str(err.value).startswith(f"{path}: ")
    assert "--fresh" in str(err.value)


def test_plain_files_load(tmp_path: Path) -> None:
    robot = qpguide.load_robot(MODELS / "volksbot.toml")
    ref = qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)
    res = simulate(robot, qpguide.make_controller("sigma", robot), ref, POSE0, 0.5, 0.01)
    # the plain format (to_npz without compact), written by hand
    arrays = {k: getattr(res, k) for k in SimResult.ARRAYS}
    header = {"task_names": res.task_names, "fallbacks": 0, "meta": res.meta}
    arrays["header_json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    with open(tmp_path / "old.npz", "wb") as f:
        np.savez_compressed(f, **arrays)
    back = SimResult.from_npz(tmp_path / "old.npz")
    for k in SimResult.ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(res, k))


# ---------------------------------------------------------------- provenance

STUDY = four_run_study("prov", "provenance")

CLEAN = "a07be60d15a70e6a0fc220ac8072c9ec19ce91c5"
OTHER = "b12c3d4e5f60718293a4b5c6d7e8f90123456789"


def _run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, revision: str) -> Any:
    monkeypatch.setattr(provenance, "git_revision", lambda: revision)
    path = tmp_path / "prov.toml"
    if not path.exists():
        path.write_text(STUDY)
    return run_study(load_study(path), tmp_path / "out", progress=False)


def _files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in [out / "environment.json",
                                             *sorted((out / "runs").glob("*.json"))]}


def test_reusing_runs_keeps_their_provenance_and_a_recomputed_run_mixes_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    assert _run(tmp_path, monkeypatch, CLEAN).executed == 4
    env = json.loads((out / "environment.json").read_text())
    assert env["git_revision"] == CLEAN and env["dirty"] is False
    date = env["date"]
    assert env["provenance"]["text"] == f"4 runs computed at a07be60 (clean) on {date[:16]} UTC"
    rec = json.loads(next((out / "runs").glob("*.json")).read_text())
    assert rec["provenance"]["git_revision"] == CLEAN and rec["provenance"]["dirty"] is False
    assert rec["provenance"]["date"] == date
    before = _files(out)

    # a later invocation at another, dirty revision reuses everything: nothing changes
    again = _run(tmp_path, monkeypatch, OTHER + "+dirty")
    assert (again.executed, again.skipped) == (0, 4)
    assert _files(out) == before
    assert Results(out).provenance.startswith("4 runs computed at a07be60 (clean)")

    # one run recomputed there: mixed provenance, counted per revision
    victim = sorted((out / "runs").glob("*.sigma.*.json"))[0]
    victim.unlink()
    mixed = _run(tmp_path, monkeypatch, OTHER + "+dirty")
    assert (mixed.executed, mixed.skipped) == (1, 3)
    env = json.loads((out / "environment.json").read_text())
    groups = env["provenance"]["groups"]
    assert [(g["git_revision"], g["dirty"], g["runs"]) for g in groups] == [
        (CLEAN, False, 3), (OTHER, True, 1)]
    assert env["git_revision"] == f"mixed: 3 at {CLEAN}, 1 at {OTHER}+dirty"
    assert env["dirty"] is True and env["first_date"] == date and env["date"] >= date
    text = Results(out).provenance
    assert text.startswith("4 runs: 3 runs computed at a07be60 (clean) on ")
    assert "; 1 run computed at b12c3d4 (uncommitted changes) on " in text
    # the other records are untouched
    after = _files(out)
    for name, data in before.items():
        if name not in ("environment.json", victim.name):
            assert after[name] == data


def test_a_folder_without_per_run_provenance_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    _run(tmp_path, monkeypatch, CLEAN)
    # records without provenance: the folder is not read, its runs are computed again
    victims = sorted((out / "runs").glob("*.json"))
    for p in victims:
        rec = json.loads(p.read_text())
        del rec["provenance"]
        p.write_text(json.dumps(rec))
    with pytest.raises(StudyError, match="lacks 'provenance'") as err:
        Results(out)
    assert str(err.value).split(": ")[0] in {str(p) for p in victims}
    with pytest.warns(UserWarning, match="lacks 'provenance'; computing the run again"):
        again = _run(tmp_path, monkeypatch, OTHER)
    assert (again.executed, again.skipped) == (4, 0)
    assert Results(out).provenance.startswith("4 runs computed at b12c3d4 (clean)")


def test_a_subnormal_column_is_stored_exactly_without_warnings() -> None:
    """The fixed-point step of a column of subnormal values would underflow to 0."""
    import warnings

    from qpguide.sim.result import _decode_fixed, _encode_fixed

    a = np.column_stack([np.full(5, 5e-324), np.linspace(-8.7, 8.7, 5)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        encoded = _encode_fixed(a)
    assert encoded is not None
    info, data = encoded
    back = _decode_fixed(info, data, a.shape)
    assert np.array_equal(back[:, 0], a[:, 0])
    assert np.all(np.abs(back) <= np.abs(a))
