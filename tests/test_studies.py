"""Study files, expansion into runs, the runner, storage and resume."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpguide
from qpguide.cli import main
from qpguide.errors import StudyError
from qpguide.results.folder import ResultsFolder
from qpguide.studies import execute as execute_mod
from qpguide.studies.expand import expand
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from tests.factories import (
    MODELS,
    PAPER_CIRCLE,
    ROOT,
    STUDIES,
    WALL_TIME_COLUMNS,
    WriteStudy,
    laws,
    random_initial,
    read_csv,
    study_preamble,
    write_study,
)

TINY = (study_preamble("tiny", "two laws, both priorities, a named and two random initial "
                      "conditions", duration=4.0, priorities=("position", "heading"))
        + 'plants = ["kinematic"]\n[gains]\nkr = 2.0\nkphi = 2.0\n'
        + "[tolerances]\nposition = 0.05\nheading = 0.05\n" + laws("clip", "sigma")
        + PAPER_CIRCLE + random_initial(2, 3, (0.5, 1.0), (10.0, 90.0)))


def write_tiny(tmp: Path, text: str = TINY, name: str = "tiny.toml") -> Path:
    return write_study(tmp, text, name)


def comparable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the wall-time columns, NaN made comparable."""
    out = []
    for r in rows:
        out.append({k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in r.items() if k not in WALL_TIME_COLUMNS})
    return out


# ---------------------------------------------------------------- schema: clear errors

def _error(study_file: WriteStudy, text: str) -> str:
    with pytest.raises(StudyError) as exc:
        load_study(study_file(text, "bad.toml"))
    msg = str(exc.value)
    assert "bad.toml" in msg
    return msg


VB = str(MODELS / "volksbot.toml")


@pytest.mark.parametrize(("old", "new", "needles"), [
    ("duration = 4.0", "duration = 4.0\ndurration = 3.0",
     ["field 'durration'", "unknown key", "duration"]),
    ('name = "sigma"', 'name = "sigma"\noptoins = {}', ["field 'controller[1].optoins'"]),
    ("radius = 1.0", "radius = 1.0\nsize = 2.0", ["field 'reference[0].size'", "radius"]),
    ("duration = 4.0\n", "", ["field 'duration': is missing"]),
    ("duration = 4.0", 'duration = "4 s"', ["field 'duration'", "must be a number"]),
    ('name = "clip"', 'name = "sigmma"',
     ["field 'controller[0].name'", "sigmma", *qpguide.available_controllers()]),
    ('type = "circle"', 'type = "spiral"', ["field 'reference[0].type'", "lemniscate"]),
    (VB, "nowhere/robot.toml", ["field 'robots[0]'", "not found", "relative to the study"]),
    ("dt = 0.02", "dt = 0.03", ["field 'dt'"]),
    ("kr = 2.0", "kr = [[1.0, 2.0], [2.0, 1.0]]", ["field 'gains.kr'", "positive definite"]),
    ('name = "clip"', 'name = "sigma"', ["duplicate", "controller[1]"]),
    ("position_error = [0.5, 1.0]", "position_error = [1.0, 0.5]",
     ["field 'random_initial.position_error'"]),
    ('plants = ["kinematic"]', 'plants = ["kinematik"]', ["field 'plants[0]'", "kinematic"]),
    ('priorities = ["position", "heading"]', 'priorities = ["speed"]', ["field 'priorities'"]),
])
def test_a_bad_value_is_refused_naming_the_field(study_file: WriteStudy, old: str, new: str,
                                                 needles: list[str]) -> None:
    assert TINY.count(old) == 1
    msg = _error(study_file, TINY.replace(old, new))
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_unknown_controller_option_fails_before_the_runs(tmp_path: Path) -> None:
    study = load_study(write_tiny(tmp_path, TINY.replace(
        'name = "sigma"', 'name = "sigma"\noptions = { c_1 = 0.5 }')))
    with pytest.raises(StudyError) as exc:
        run_study(study, tmp_path / "out", progress=False)
    assert "field 'controller[1].options'" in str(exc.value) and "c_1" in str(exc.value)
    assert not list((tmp_path / "out" / "runs").glob("*.json"))


@pytest.mark.parametrize("plant, expected", [
    ('{ plant = "dynamic", lowlevel = "pdi" }', "pdi"),
    ('{ plant = "dynamic", lowlevel = "pid", bogus = 1 }', "bogus"),
])
def test_bad_plant_options_fail_before_the_runs(tmp_path: Path, plant: str,
                                                expected: str) -> None:
    study = load_study(write_tiny(tmp_path, TINY.replace('plants = ["kinematic"]',
                                                          f"plants = [{plant}]")))
    with pytest.raises(StudyError) as exc:
        run_study(study, tmp_path / "out", progress=False)
    assert "field 'plants[0]'" in str(exc.value) and expected in str(exc.value)


def test_shipped_studies_load_and_expand() -> None:
    counts = {}
    for p in sorted(STUDIES.glob("*.toml")):
        study = load_study(p)
        runs = expand(study)
        assert len({r.run_id for r in runs}) == len(runs)
        counts[study.name] = (study, runs)
    assert {"paper_fig4", "montecarlo", "geometries", "aggressive"} <= set(counts)
    mc, mc_runs = counts["montecarlo"]
    assert mc.random_initial is not None and mc.random_initial.count >= 100
    assert {r.controller.name for r in mc_runs} >= {"sigma", "exact"}
    geo, _ = counts["geometries"]
    assert {r.name for r in geo.robots} == {"volksbot", "robotino", "youbot", "omni4", "omni6"}
    fig4, _ = counts["paper_fig4"]
    assert {c.name for c in fig4.controllers} >= {"unsaturated", "clip", "scale", "sigma"}


def test_robot_tables_label_and_override_the_model_file(tmp_path: Path) -> None:
    vb = MODELS / "volksbot.toml"
    text = TINY.replace(f'robots = ["{vb}"]', f"""robots = [
    "{vb}",
    {{ file = "{vb}", name = "volksbot_mu03", set = {{ "dynamics.mu" = 0.3 }} }},
]""")
    study = load_study(write_tiny(tmp_path, text))
    assert [r.name for r in study.robots] == ["volksbot", "volksbot_mu03"]
    runs = expand(study)
    by_robot = {r.robot: r for r in runs}
    assert execute_mod.run_robot(by_robot["volksbot_mu03"]).require_dynamics().mu == 0.3
    assert execute_mod.run_robot(by_robot["volksbot"]).require_dynamics().mu != 0.3
    # the override is part of the run's identity: changing it reruns the run
    changed = expand(load_study(write_tiny(tmp_path, text.replace("0.3", "0.4"))))
    fp = {r.run_id: r.fingerprint() for r in runs}
    assert all(fp[r.run_id] != r.fingerprint() for r in changed if r.robot == "volksbot_mu03")
    assert all(fp[r.run_id] == r.fingerprint() for r in changed if r.robot == "volksbot")


@pytest.mark.parametrize("entry, field, words", [
    ('{ file = "VB", set = { "dynamics.muu" = 0.3 } }', "robots[0]", "muu"),
    ('{ file = "VB", set = 0.3 }', "robots[0].set", "table of dotted keys"),
    ('{ file = "VB", nmae = "x" }', "robots[0].nmae", "unknown key"),
])
def test_bad_robot_tables_name_the_field(study_file: WriteStudy, entry: str, field: str,
                                         words: str) -> None:
    vb = MODELS / "volksbot.toml"
    msg = _error(study_file, TINY.replace(f'robots = ["{vb}"]',
                                        f"robots = [{entry.replace('VB', str(vb))}]"))
    assert f"field '{field}'" in msg and words in msg


def test_a_users_mjcf_is_part_of_the_fingerprint_and_of_the_results_folder(
        tmp_path: Path) -> None:
    from qpguide.reporting.results import Results
    from qpguide.sim.plants.mujoco_model import build_model

    vb = qpguide.load_robot(MODELS / "volksbot.toml")
    xml = build_model(vb).xml
    for h in range(3):
        xml = xml.replace(f'name="wheel{h}" type="hinge"', f'name="axle_{h}" type="hinge"')
    (tmp_path / "mine.xml").write_text(xml)
    model = (MODELS / "volksbot.toml").read_text() + (
        '\n[contact]\nmjcf = "mine.xml"\nwheel_joints = ["axle_0", "axle_1", "axle_2"]\n')
    (tmp_path / "mine.toml").write_text(model)
    text = (TINY.replace(str(MODELS / "volksbot.toml"), str(tmp_path / "mine.toml"))
            .replace('[[controller]]\nname = "clip"\n', "")
            .replace('plants = ["kinematic"]',
                     'plants = [{ plant = "mujoco", lowlevel = "pid" }]')
            .replace("duration = 4.0", "duration = 0.2"))
    text = text[:text.index("[random_initial]")]
    study = load_study(write_tiny(tmp_path, text))
    runs = expand(study)
    assert runs and all(r.robot_assets == (str(tmp_path / "mine.xml"),) for r in runs)
    before = {r.run_id: r.fingerprint() for r in runs}
    run_study(study, tmp_path / "out", progress=False)
    # the copy in the results folder rebuilds the same robot, MJCF included
    res = Results(tmp_path / "out")
    robot = res.robot("mine")
    assert robot.contact is not None and robot.contact.mjcf is not None
    assert robot.contact.mjcf.parent == (tmp_path / "out" / "models").resolve()
    assert robot.contact.mjcf.read_text() == xml
    assert res.robot_overrides("mine") == {"contact.mjcf": "mine.mine.xml"}
    assert res.folder.model_file("mine")["name"] == robot.name
    with pytest.raises(StudyError, match="robot"):
        res.folder.model_file("../../outside")
    from qpguide.reporting.overview_pages import robot_page

    page = "\n".join(t.get_text() for t in robot_page(res, "mine").texts)
    assert 'models/mine.toml --set contact.mjcf="mine.mine.xml"' in page
    # editing the MJCF changes every fingerprint, so a resume reruns the runs
    (tmp_path / "mine.xml").write_text(xml + "<!-- edited -->\n")
    assert all(before[r.run_id] != r.fingerprint() for r in expand(study))


def test_runs_record_their_low_level_loop(tmp_path: Path) -> None:
    text = TINY.replace('plants = ["kinematic"]', """plants = [
    "kinematic",
    { plant = "dynamic" },
    { plant = "dynamic", lowlevel = "computed_torque" },
]""")
    runs = expand(load_study(write_tiny(tmp_path, text)))
    assert {r.plant.name: r.axes["lowlevel"] for r in runs} == {
        "kinematic": "", "dynamic": "pid", "dynamic_computed_torque": "computed_torque"}


def test_a_plant_can_run_a_subset_of_the_controllers(tmp_path: Path,
                                                    study_file: WriteStudy) -> None:
    text = TINY.replace('plants = ["kinematic"]', """plants = [
    "kinematic",
    { plant = "dynamic", lowlevel = "pid", controllers = ["sigma"] },
]""")
    runs = expand(load_study(write_tiny(tmp_path, text)))
    on_dynamic = {r.controller.label for r in runs if r.plant.name == "dynamic_pid"}
    on_kinematic = {r.controller.label for r in runs if r.plant.name == "kinematic"}
    assert on_dynamic == {"sigma"} and on_kinematic == {"clip", "sigma"}
    msg = _error(study_file, text.replace('controllers = ["sigma"]', 'controllers = ["sigmaa"]'))
    assert "field 'plants[1].controllers[0]'" in msg and "sigmaa" in msg and "clip" in msg


# ---------------------------------------------------------------- expansion

def test_expansion_is_the_product_and_baselines_run_once(tmp_path: Path) -> None:
    study = load_study(write_tiny(tmp_path))
    runs = expand(study)
    # 3 initial conditions x (clip once + sigma twice)
    assert len(runs) == 3 * (1 + 2)
    assert {r.priority for r in runs if r.controller.name == "clip"} == {"none"}
    assert {r.priority for r in runs if r.controller.name == "sigma"} == {"position", "heading"}
    assert "volksbot.circle.paper.kinematic.sigma.heading" in {r.run_id for r in runs}


def test_run_ids_do_not_depend_on_the_order_in_the_file(tmp_path: Path) -> None:
    a = load_study(write_tiny(tmp_path))
    swapped = TINY.replace('[[controller]]\nname = "clip"\n[[controller]]\nname = "sigma"',
                           '[[controller]]\nname = "sigma"\n[[controller]]\nname = "clip"')
    assert swapped != TINY
    b = load_study(write_tiny(tmp_path, swapped, "swapped.toml"))
    fa = {r.run_id: r.fingerprint() for r in expand(a)}
    fb = {r.run_id: r.fingerprint() for r in expand(b)}
    assert fa == fb


def test_random_initial_conditions_are_seeded_errors_about_the_reference(
        tmp_path: Path) -> None:
    study = load_study(write_tiny(tmp_path, TINY.replace("count = 2", "count = 50")))
    ri = study.random_initial
    assert ri is not None
    ref = study.references[0]
    poses = ri.poses(ref)
    again = ri.poses(ref)
    assert poses == again
    s0 = ref.build()(0.0)
    e_r = np.array([math.hypot(s0.r[0] - p.pose[0], s0.r[1] - p.pose[1]) for p in poses])
    e_phi = np.array([abs(s0.phi - p.pose[2]) for p in poses])
    assert np.all((e_r >= 0.5 - 1e-12) & (e_r <= 1.0 + 1e-12))
    assert np.all((e_phi >= math.radians(10) - 1e-12) & (e_phi <= math.radians(90) + 1e-12))
    signs = {np.sign(s0.phi - p.pose[2]) for p in poses}
    assert signs == {-1.0, 1.0}
    other = ri.model_copy(update={"seed": ri.seed + 1}).poses(ref)
    assert [p.pose for p in other] != [p.pose for p in poses]


# ---------------------------------------------------------------- runner and storage

@pytest.fixture(scope="module")
def serial_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    tmp = tmp_path_factory.mktemp("serial")
    study = load_study(write_tiny(tmp))
    outcome = run_study(study, tmp / "out", progress=False)
    assert outcome.executed == 9 and outcome.failed == 0
    return tmp / "out", outcome.rows


def folder_state(folder: Path) -> dict[str, tuple[str, int]]:
    """Every file under ``folder``: its SHA-256 and modification time [ns]."""
    return {p.relative_to(folder).as_posix(): (hashlib.sha256(p.read_bytes()).hexdigest(),
                                               p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_rerun_that_reuses_every_run_changes_no_file_and_redraws_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study, out = write_tiny(tmp_path), tmp_path / "out"
    command = ["run", str(study), "-o", str(out), "--jobs", "1", "--quiet"]
    assert main(command) == 0
    before = folder_state(out)
    assert "report.pdf" in before and "timing.json" in before
    capsys.readouterr()
    assert main(command) == 0
    printed = capsys.readouterr().out
    assert "(0 executed, 9 reused, 0 failed)" in printed and "is up to date" in printed
    assert folder_state(out) == before
    timing = json.loads((out / "timing.json").read_text())
    assert timing["executed"] == 9 and timing["runs"] == 9
    assert timing["command"] == "qpguide " + " ".join(command)
    assert timing["machine"]["cores"] >= 1 and timing["git_revision"] and timing["date"]
    assert [i["executed"] for i in timing["invocations"]] == [9]
    # another report file: that file is drawn, nothing else changes
    assert main([*command, "--report", str(out / "other.pdf")]) == 0
    after = folder_state(out)
    assert set(after) == {*before, "other.pdf"}
    assert {k: v for k, v in after.items() if k != "other.pdf"} == before
    # a missing report, or one older than a file of the folder, is drawn again
    (out / "report.pdf").unlink()
    assert main(command) == 0
    assert (out / "report.pdf").is_file()
    drawn = (out / "report.pdf").stat().st_mtime_ns
    os.utime(out / "metrics.csv", ns=(drawn + 1, drawn + 1))
    assert main(command) == 0
    assert (out / "report.pdf").stat().st_mtime_ns > drawn
    assert json.loads((out / "timing.json").read_text()) == timing


def test_a_rerun_that_adds_runs_lists_every_invocation(tmp_path: Path) -> None:
    out = tmp_path / "out"
    one = TINY.replace('[[controller]]\nname = "sigma"\n', "")
    run_study(load_study(write_tiny(tmp_path, one)), out, progress=False)
    first = json.loads((out / "timing.json").read_text())
    outcome = run_study(load_study(write_tiny(tmp_path)), out, progress=False)
    assert (outcome.executed, outcome.skipped) == (6, 3)
    timing = json.loads((out / "timing.json").read_text())
    assert [(i["executed"], i["skipped"]) for i in timing["invocations"]] == [(3, 0), (6, 3)]
    assert timing["invocations"][0] == first["invocations"][0]
    assert {k: timing[k] for k in ("executed", "skipped", "runs")} == {
        "executed": 6, "skipped": 3, "runs": 9}
    # computing every run again starts the list anew
    run_study(load_study(write_tiny(tmp_path)), out, progress=False, fresh=True)
    again = json.loads((out / "timing.json").read_text())
    assert [i["executed"] for i in again["invocations"]] == [9]


def test_results_folder_layout(serial_run: tuple[Path, list[dict[str, Any]]]) -> None:
    out, rows = serial_run
    expected = ["study.toml", "environment.json", "feasibility.json", "timing.json",
                "metrics.csv", "models/volksbot.toml"]
    if importlib.util.find_spec("pyarrow") is not None:
        expected.append("metrics.parquet")
    for name in expected:
        assert (out / name).exists(), name
    assert len(list((out / "runs").glob("*.npz"))) == 9
    assert not list(out.rglob("*.tmp"))
    env = json.loads((out / "environment.json").read_text())
    assert {"qpguide", "numpy", "casadi", "osqp", "python"} <= set(env["versions"])
    assert env["seed"] == 3 and env["git_revision"] and env["date"]
    assert env["machine"]["cores"] >= 1
    assert env["provenance"]["runs"] == 9 and env["provenance"]["text"].startswith("9 runs ")
    rec = json.loads(next((out / "runs").glob("*.json")).read_text())
    assert rec["provenance"]["date"] == env["date"]
    assert env["git_revision"].startswith(rec["provenance"]["git_revision"])
    assert (out / "study.toml").read_text() == TINY


def test_metrics_table_matches_compute_metrics_and_round_trips(
        serial_run: tuple[Path, list[dict[str, Any]]]) -> None:
    out, rows = serial_run
    assert comparable(read_csv(out / "metrics.csv")) == comparable(rows)
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(out / "metrics.parquet").to_pylist()
    assert [r["run_id"] for r in table] == [r["run_id"] for r in rows]
    assert [r["iae_position"] for r in table] == [r["iae_position"] for r in rows]
    for r in rows:
        res = qpguide.SimResult.from_npz(out / "runs" / f"{r['run_id']}.npz")
        m = qpguide.compute_metrics(res, 0.05, 0.05)
        assert m.iae_position == r["iae_position"]
        assert m.settle_heading == r["settle_heading"] or (
            math.isnan(m.settle_heading) and math.isnan(r["settle_heading"]))
        assert res.meta["run_id"] == r["run_id"]


def test_a_run_that_raises_is_recorded_and_the_study_goes_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    study = load_study(write_tiny(tmp_path))
    real = execute_mod.simulate
    target = "volksbot.circle.random001.kinematic.sigma.position"

    def failing(robot: Any, controller: Any, reference: Any, pose0: Any, *a: Any,
                **k: Any) -> Any:
        pose = next(r.initial.pose for r in expand(study) if r.run_id == target)
        if (tuple(pose0) == pose and controller.name == "sigma"
                and controller.priority == "position"):
            raise RuntimeError("injected failure")
        return real(robot, controller, reference, pose0, *a, **k)

    monkeypatch.setattr(execute_mod, "simulate", failing)
    outcome = run_study(study, tmp_path / "out", executor="serial", progress=False)
    bad = [r for r in outcome.rows if r["status"] != "ok"]
    assert [r["run_id"] for r in bad] == [target]
    assert "RuntimeError: injected failure" in bad[0]["error"]
    assert outcome.failed == 1 and len(outcome.rows) == 9
    rec = json.loads((tmp_path / "out" / "runs" / f"{target}.json").read_text())
    assert "injected failure" in rec["traceback"]
    # On resume the failed run, and only it, runs again.
    monkeypatch.setattr(execute_mod, "simulate", real)
    again = run_study(study, tmp_path / "out", executor="serial", progress=False)
    assert (again.executed, again.skipped, again.failed) == (1, 8, 0)


def test_interrupted_study_resumes_without_redoing_finished_runs(
        tmp_path: Path, serial_run: tuple[Path, list[dict[str, Any]]]) -> None:
    study = load_study(write_tiny(tmp_path))
    stored: list[str] = []

    def interrupt(outcome: Any) -> None:
        stored.append(outcome.run_id)
        if len(stored) == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, tmp_path / "out", executor="serial", progress=False,
                  on_outcome=interrupt)
    runs = tmp_path / "out" / "runs"
    before = {p.name: p.read_bytes() for p in runs.glob("*.json")}
    assert len(before) == 4
    resumed: list[str] = []
    outcome = run_study(study, tmp_path / "out", executor="serial", progress=False,
                        on_outcome=lambda o: resumed.append(o.run_id))
    assert (outcome.executed, outcome.skipped) == (5, 4)
    assert not set(resumed) & set(stored)
    for name, data in before.items():
        assert (runs / name).read_bytes() == data
    assert comparable(outcome.rows) == comparable(serial_run[1])


def test_killed_study_resumes(tmp_path: Path) -> None:
    """SIGKILL right after the second run is stored (the process kills itself from the
    runner's outcome hook, so where it dies does not depend on timing): a rerun reuses
    the two runs byte for byte and computes the other seven."""
    path = write_tiny(tmp_path)
    out = tmp_path / "out"
    script = (
        "import os, signal, sys\n"
        "from qpguide.studies.runner import run_study\n"
        "from qpguide.studies.schema import load_study\n"
        "done = []\n"
        "def hook(outcome):\n"
        "    done.append(outcome.run_id)\n"
        "    if len(done) == 2:\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "run_study(load_study(sys.argv[1]), sys.argv[2], executor='serial', progress=False,\n"
        "          on_outcome=hook)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", script, str(path), str(out)], env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    done = {p.name: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert len(done) == 2
    assert not (out / "metrics.csv").exists()
    outcome = run_study(load_study(path), out, executor="serial", progress=False)
    assert (outcome.skipped, outcome.executed) == (2, 7)
    for name, data in done.items():
        assert (out / "runs" / name).read_bytes() == data


def test_changing_the_study_reruns_only_what_changed(tmp_path: Path) -> None:
    path = write_tiny(tmp_path)
    run_study(load_study(path), tmp_path / "out", progress=False)
    changed = TINY.replace('[[controller]]\nname = "clip"',
                           '[[controller]]\nname = "clip"\n[[controller]]\nname = "scale"')
    outcome = run_study(load_study(write_tiny(tmp_path, changed)), tmp_path / "out",
                        progress=False)
    assert (outcome.executed, outcome.skipped) == (3, 9)
    outcome = run_study(load_study(write_tiny(tmp_path, changed.replace(
        "heading = 0.05", "heading = 0.02"))), tmp_path / "out", progress=False)
    assert outcome.executed == 12  # tolerances change every run's metrics


def test_one_writer_per_results_folder(tmp_path: Path) -> None:
    study = load_study(write_tiny(tmp_path))
    with ResultsFolder(tmp_path / "out").lock():
        with pytest.raises(StudyError, match="another 'qpguide run' or 'qpguide tune' is writing"):
            run_study(study, tmp_path / "out", progress=False)
    assert run_study(study, tmp_path / "out", progress=False).executed == 9


def test_process_pool_gives_the_serial_metrics(
        tmp_path: Path, serial_run: tuple[Path, list[dict[str, Any]]]) -> None:
    study = load_study(write_tiny(tmp_path))
    outcome = run_study(study, tmp_path / "out", jobs=2, executor="process", progress=False)
    assert comparable(outcome.rows) == comparable(serial_run[1])
    for r in serial_run[1]:
        a = qpguide.SimResult.from_npz(serial_run[0] / "runs" / f"{r['run_id']}.npz")
        b = qpguide.SimResult.from_npz(tmp_path / "out" / "runs" / f"{r['run_id']}.npz")
        np.testing.assert_array_equal(a.pose, b.pose)
        np.testing.assert_array_equal(a.e_r, b.e_r)


def test_dask_local_cluster_gives_the_serial_metrics(
        tmp_path: Path, serial_run: tuple[Path, list[dict[str, Any]]]) -> None:
    distributed = pytest.importorskip("distributed")
    study = load_study(write_tiny(tmp_path))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        outcome = run_study(study, tmp_path / "out", executor="dask",
                            scheduler=cluster.scheduler_address, progress=False)
    assert comparable(outcome.rows) == comparable(serial_run[1])


def test_infeasible_reference_is_warned_about_and_recorded(tmp_path: Path) -> None:
    study = load_study(write_tiny(tmp_path, TINY.replace("speed = 0.2", "speed = 0.3")))
    with pytest.warns(UserWarning, match=r"eqs. \(36\)-\(37\)"):
        outcome = run_study(replace(study, random_initial=None), tmp_path / "out",
                            progress=False)
    assert outcome.failed == 0
    assert all(r["feasible"] is False and r["position_load"] > 0.5 for r in outcome.rows)


@pytest.mark.slow
def test_montecarlo_study_runs_in_parallel(tmp_path: Path) -> None:
    study = load_study(STUDIES / "montecarlo.toml")
    outcome = run_study(study, tmp_path / "mc", jobs=2, progress=False)
    assert outcome.failed == 0 and len(outcome.rows) >= 100 * 4
    sigma_pos = [r for r in outcome.rows if r["label"] == "sigma" and r["priority"] == "position"]
    assert len(sigma_pos) == 100
    assert all(r["max_bound_ratio"] <= 1.0 + 1e-9 for r in sigma_pos)
