"""The study runner's batches: same results as one run at a time, resumable, storage modes."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import qpguide.studies.execute as execute_mod
from qpguide.errors import StudyError
from qpguide.reporting.pdf import write_report
from qpguide.reporting.results import Results
from qpguide.results.packs import pack_files
from qpguide.sim.result import SimResult
from qpguide.studies.execute import MIN_BATCH, plan_work
from qpguide.studies.expand import expand
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from tests.factories import MODELS, PAPER_CIRCLE, laws, random_initial, study_preamble, write_study

STARTS = 2 * MIN_BATCH + 3


def _study(tmp_path: Path, series: str = "full", name: str = "batched",
           dt: float = 0.02) -> Path:
    text = (study_preamble(name, duration=2.0, dt=dt, priorities=("position", "heading"))
            + f'[storage]\nseries = "{series}"\n' + laws("sigma")
            + '[[controller]]\nname = "exact"\nlabel = "exact_c1"\noptions = { c1 = 0.8 }\n'
            + laws("lexqp") + PAPER_CIRCLE
            + random_initial(STARTS, 3, (0.5, 2.0), (0.0, 180.0)))
    return write_study(tmp_path, text, f"{name}.toml")


def _rows(folder: Path) -> dict[str, dict[str, str]]:
    with open(folder / "metrics.csv", newline="") as f:
        return {r["run_id"]: r for r in csv.DictReader(f)}


def _assert_same_rows(one: Path, other: Path) -> dict[str, dict[str, str]]:
    """The metrics tables of two folders agree within 1e-9 (wall times aside)."""
    a, b = _rows(one), _rows(other)
    assert a.keys() == b.keys()
    timing = {"cmd_time_median", "cmd_time_p99", "wall_time"}
    for run_id, ra in a.items():
        for col, va in ra.items():
            vb = b[run_id][col]
            if col in timing or va == vb:
                continue
            assert float(va) == pytest.approx(float(vb), rel=0, abs=1e-9), (run_id, col)
    return a


def test_plan_work_batches_the_closed_forms_only(tmp_path: Path) -> None:
    specs = expand(load_study(_study(tmp_path)))
    items = plan_work(specs, workers=2)
    assert sorted(s.run_id for item in items for s in item) == sorted(s.run_id for s in specs)
    batches = [item for item in items if len(item) > 1]
    assert batches and all(len(b) >= MIN_BATCH for b in batches)
    for b in batches:
        assert {s.controller.name for s in b} <= {"sigma", "exact"}
        assert len({(s.controller.name, s.priority) for s in b}) == 1
    # each (law, priority) group of 1 + STARTS runs is shared between the two workers
    assert len(batches) == 2 * 2 * 2
    # alone: lexqp, and sigma from the named start (its record explains the gap to exact
    # from its whole series, which a batch keeping metrics only would not keep)
    singles = [item[0] for item in items if len(item) == 1]
    assert {(s.controller.name, s.initial.name) for s in singles if s.controller.name != "lexqp"
            } == {("sigma", "paper")}


def test_batches_give_the_metrics_of_single_runs(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    study = load_study(_study(tmp_path))
    batched = run_study(study, tmp_path / "batched", progress=False)
    assert batched.failed == 0
    packs = pack_files(tmp_path / "batched" / "runs")
    assert packs, "the closed-form runs were not batched"
    monkeypatch.setattr(execute_mod, "MIN_BATCH", 10**9)  # every run alone
    single = run_study(study, tmp_path / "single", progress=False)
    assert not pack_files(tmp_path / "single" / "runs")
    a = _assert_same_rows(tmp_path / "batched", tmp_path / "single")
    assert batched.executed == single.executed == len(a)
    # the time series too, and the report reads both folders
    rid = next(r for r in a if ".random004." in r and ".sigma.heading" in r)
    sa = SimResult.from_npz(tmp_path / "batched" / "runs" / f"{rid}.npz")
    sb = SimResult.from_npz(tmp_path / "single" / "runs" / f"{rid}.npz")
    np.testing.assert_allclose(sa.pose, sb.pose, rtol=0, atol=1e-6)  # fixed-point storage
    np.testing.assert_allclose(sa.e_r, sb.e_r, rtol=0, atol=1e-9)
    assert sa.meta["run_id"] == rid and sa.meta["batch_size"] > 1


def test_a_batched_study_resumes_and_recomputes_what_is_lost(tmp_path: Path) -> None:
    study = load_study(_study(tmp_path))
    out = tmp_path / "out"
    first = run_study(study, out, progress=False)
    again = run_study(study, out, progress=False)
    assert again.executed == 0 and again.skipped == first.executed
    packs = pack_files(out / "runs")
    lost = json.loads(packs[0].read_text())["records"]
    packs[0].unlink()
    third = run_study(study, out, progress=False)
    assert third.executed == len(lost)
    # a damaged pack is named, and its runs computed again
    pack = pack_files(out / "runs")[0]
    n = len(json.loads(pack.read_text())["records"])
    pack.write_text("{not json")
    with pytest.warns(UserWarning, match=pack.name):
        fourth = run_study(study, out, progress=False)
    assert fourth.executed == n
    Results(out)  # the folder verifies


def test_a_run_stored_again_alone_leaves_its_pack(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    study = load_study(_study(tmp_path))
    out = tmp_path / "out"
    run_study(study, out, progress=False)
    monkeypatch.setattr(execute_mod, "MIN_BATCH", 10**9)
    run_study(study, out, progress=False, fresh=True)
    assert not pack_files(out / "runs")  # every record moved to its own file
    assert len(list((out / "runs").glob("*.json"))) == len(expand(study))
    Results(out)


def test_a_failing_batch_runs_its_runs_alone(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("batch failed")

    monkeypatch.setattr(execute_mod, "simulate_batch", broken)
    outcome = run_study(load_study(_study(tmp_path)), tmp_path / "out", progress=False)
    assert outcome.failed == 0
    packs = pack_files(tmp_path / "out" / "runs")
    assert packs  # stored together, as they came back
    for pack in packs:
        for rec in json.loads(pack.read_text())["records"].values():
            assert rec["status"] == "ok" and "batch_size" not in rec  # each computed alone


def test_metrics_only_storage(tmp_path: Path) -> None:
    study = load_study(_study(tmp_path, "none", "lean"))
    out = tmp_path / "out"
    outcome = run_study(study, out, progress=False)
    assert outcome.failed == 0
    assert not list((out / "runs").glob("*.npz"))
    res = Results(out)
    rid = next(r["run_id"] for r in res.rows if r["controller"] == "sigma")
    assert not res.has_series(rid)
    with pytest.raises(StudyError, match='series = "none"'):
        res.run(rid)
    info = write_report(out, tmp_path / "lean.pdf")
    assert "scenario" not in info.sections and "random" in info.sections
    assert run_study(study, out, progress=False).executed == 0  # resumes without series


def test_decimated_storage(tmp_path: Path) -> None:
    """Series at every second instant (400 steps), metrics of the full runs."""
    from qpguide.metrics import compute_metrics

    out = tmp_path / "out"
    study = load_study(_study(tmp_path, "decimated", "thin", dt=0.005))
    run_study(study, out, progress=False)
    rows = _rows(out)
    full = tmp_path / "full"
    run_study(load_study(_study(tmp_path, "full", "thin", dt=0.005)), full, progress=False)
    told_apart = 0
    for rid, row in rows.items():
        sim = SimResult.from_npz(out / "runs" / f"{rid}.npz")
        whole = SimResult.from_npz(full / "runs" / f"{rid}.npz")
        assert sim.meta["decimation"] == 2 and sim.t.size == 201
        np.testing.assert_array_equal(sim.e_r, whole.e_r[::2])
        stored = float(row["iae_position"])
        assert stored == compute_metrics(whole).iae_position
        told_apart += compute_metrics(sim).iae_position != stored
    assert told_apart == len(rows)  # the decimated series' IAE differs: these are not it
def test_batches_on_a_dask_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    study = load_study(_study(tmp_path, "none", "lean"))
    run_study(study, tmp_path / "serial", progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        outcome = run_study(study, tmp_path / "dask", jobs=2, executor="dask",
                            scheduler=cluster.scheduler_address, progress=False)
    assert outcome.failed == 0 and pack_files(tmp_path / "dask" / "runs")
    _assert_same_rows(tmp_path / "serial", tmp_path / "dask")


@pytest.mark.parametrize(("table", "match"), [
    ('[storage]\nseries = "some"\n',
     r"storage\.series.*unknown value 'some'.*full, decimated, none"),
    ('[storage]\nseriess = "none"\n', r"storage\.seriess.*unknown key.*did you mean 'series'"),
])
def test_bad_storage_sections_name_the_field(tmp_path: Path, table: str, match: str) -> None:
    path = _study(tmp_path)
    path.write_text(path.read_text().replace('[storage]\nseries = "full"\n', table))
    with pytest.raises(StudyError, match=match):
        load_study(path)


def test_decimation_keeps_the_ends_and_refuses_too_few_instants() -> None:
    from factories import PAPER_POSE0, paper_reference, volksbot

    import qpguide

    robot = volksbot()
    run = qpguide.simulate(robot, qpguide.make_controller("sigma", robot), paper_reference(),
                           PAPER_POSE0, 10.03, 0.01)
    thin = run.decimated(101)
    assert thin.meta["decimation"] == 11 and thin.t.size == 93
    assert thin.t[0] == 0.0 and thin.t[-1] == run.t[-1]
    np.testing.assert_array_equal(thin.pose[-1], run.pose[-1])
    np.testing.assert_array_equal(thin.qdot_cmd, run.qdot_cmd[::11])
    with pytest.raises(ValueError, match="at least 3"):
        run.decimated(2)


def test_runs_on_a_shared_worker_pool(tmp_path: Path) -> None:
    """Two run_specs calls on one worker_pool: the serial results, and the pool lives on."""
    import os

    from qpguide.studies.runner import run_specs, worker_pool

    study = load_study(_study(tmp_path, "none", "lean"))
    specs = expand(study)
    run_study(study, tmp_path / "serial", progress=False)
    with worker_pool(2) as pool:
        first = run_specs(study, specs[: len(specs) // 2], tmp_path / "pooled", jobs=2,
                          pool=pool, progress=False)
        second = run_specs(study, specs, tmp_path / "pooled", jobs=2, pool=pool,
                           progress=False)
        assert pool.submit(os.getpid).result() != os.getpid()  # still up, in a worker
    assert first.executed + second.executed == len(specs) and second.skipped == first.executed
    _assert_same_rows(tmp_path / "serial", tmp_path / "pooled")


def _holders(folder: Path) -> dict[str, int]:
    """How many places (own record file or pack) hold each run's record."""
    count: dict[str, int] = {}
    for f in (folder / "runs").glob("*.json"):
        if f in pack_files(folder / "runs"):
            ids = list(json.loads(f.read_text())["records"])
        else:
            ids = [f.name.removesuffix(".json")]
        for i in ids:
            count[i] = count.get(i, 0) + 1
    return count


def test_a_fresh_rerun_split_otherwise_leaves_one_record_per_run(tmp_path: Path) -> None:
    study = load_study(_study(tmp_path, "none", "lean"))
    out = tmp_path / "out"
    run_study(study, out, jobs=1, progress=False)  # one batch per group
    # --jobs 2 splits each group in two: other packs, the old ones emptied and removed
    run_study(study, out, jobs=2, executor="serial", fresh=True, progress=False)
    holders = _holders(out)
    assert set(holders) == {s.run_id for s in expand(study)}
    assert set(holders.values()) == {1}
    assert run_study(study, out, jobs=1, progress=False).executed == 0
    Results(out)


def test_a_damaged_pack_is_moved_aside_and_the_folder_recovers(tmp_path: Path) -> None:
    study = load_study(_study(tmp_path, "none", "lean"))
    out = tmp_path / "out"
    run_study(study, out, jobs=1, progress=False)
    pack = pack_files(out / "runs")[0]
    pack.write_text("{not json")
    with pytest.warns(UserWarning, match="damaged"):
        run_study(study, out, jobs=2, executor="serial", progress=False)  # another split
    assert (out / "runs" / f"{pack.name}.damaged").exists() and not pack.exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert run_study(study, out, jobs=2, executor="serial", progress=False).executed == 0
    Results(out)  # the report reads the folder again


def test_a_robot_called_batch_is_not_a_pack(tmp_path: Path) -> None:
    path = _study(tmp_path, "none", "lean")
    text = path.read_text().replace(
        f'robots = ["{(MODELS / "volksbot.toml").as_posix()}"]',
        f'robots = [{{ file = "{(MODELS / "volksbot.toml").as_posix()}", name = "batch-bot" }}]')
    path.write_text(text)
    study = load_study(path)
    out = tmp_path / "out"
    run_study(study, out, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert run_study(study, out, progress=False).executed == 0
    Results(out)
