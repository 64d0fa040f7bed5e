"""What the report's pages say: no machine path, one robot page per distinct robot, the
wording rules of the generated sentences, the long tables summarised, the hatching key."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from matplotlib.colors import to_hex
from matplotlib.patches import Patch, PathPatch
from pypdf import PdfReader

from qpguide.reporting import tables as tb
from qpguide.reporting.findings import decoupling_findings, slip_growth
from qpguide.reporting.overview_pages import differing_parameters, robot_groups
from qpguide.reporting.pdf import write_report
from qpguide.reporting.results import Results
from qpguide.reporting.scenario_pages import HATCH, random_pages
from qpguide.reporting.style import variant_styles
from tests.factories import MODELS, PAPER_CIRCLE, finished_results

Row = dict[str, Any]

VOLKSBOT = (MODELS / "volksbot.toml").as_posix()
TWO_ROBOTS = f"""
name = "two_mu"
description = "one model file, two friction coefficients"
robots = [
  {{ file = "{VOLKSBOT}", name = "low", set = {{ "dynamics.mu" = 0.3 }} }},
  {{ file = "{VOLKSBOT}", name = "nominal" }},
]
duration = 1.0
dt = 0.02
priorities = ["position"]
[[controller]]
name = "sigma"
""" + PAPER_CIRCLE


def test_report_names_no_machine_path_and_draws_one_page_for_robots_differing_in_mu(
        tmp_path: Path) -> None:
    results = finished_results(tmp_path, TWO_ROBOTS)
    res = Results(results)
    assert robot_groups(res) == [("low", "nominal")]
    assert differing_parameters(res, ["low", "nominal"]) == [("dynamics.mu", [0.3, 0.6])]
    info = write_report(results, tmp_path / "r.pdf")
    text = "\n".join(p.extract_text() for p in PdfReader(info.path).pages)
    for machine in (str(tmp_path), str(Path.home()), "/tmp/", "/work/", "/home/"):
        assert machine not in text
    assert "robot: volksbot (models/low.toml)" in text
    assert info.sections.count("robot") == 1
    assert "dynamics.mu = 0.3 (low), 0.6 (nominal)" in text


def _row(label: str, prio: str, initial: str, e_r0: float, e_phi0: float, peak_r: float,
         peak_phi: float, plant: str = "kinematic", **extra: Any) -> Row:
    return {"run_id": f"{label}.{prio}.{initial}.{plant}", "robot": "r", "reference": "c",
            "initial": initial, "initial_kind": "named", "plant": plant, "label": label,
            "controller": label, "priority": prio, "status": "ok", "first": "position",
            "settle_position": 1.0, "settle_heading": 1.0, "max_bound_ratio": 1.0,
            "peak_e_r": peak_r, "growth_e_r": peak_r - e_r0,
            "peak_e_phi": peak_phi, "growth_e_phi": peak_phi - e_phi0, **extra}


def test_a_start_on_the_reference_disturbs_no_task_and_says_no_word_of_decoupling() -> None:
    rows = [_row("exact", "position", "on_reference", 0.0, 0.0, 0.0218, 0.001),
            _row("sigma", "heading", "on_reference", 0.0, 0.0, 0.004, 0.002)]
    [s] = decoupling_findings(rows, 0.01, 0.01)
    assert "disturbs no task" in s
    assert "decoupled" not in s.replace("to decouple from", "")
    assert "e_r left its 0.01 m tolerance under exact (position) 0.0218 m" in s
    assert "sigma" not in s  # 4 mm stayed within the tolerance


def test_not_decoupled_only_where_the_undisturbed_low_priority_error_leaves_its_tolerance(
        ) -> None:
    # position disturbed (1.4 m), heading on its reference
    rows = [_row("lexqp", "position", "position_only", 1.4, 0.0, 1.4, 1.55),
            _row("exact", "position", "position_only", 1.4, 0.0, 1.4, 0.008),
            _row("sigma", "heading", "position_only", 1.4, 0.0, 1.4, 0.05)]
    [s] = decoupling_findings(rows, 0.01, 0.01)
    assert ("e_phi, not the high-priority task of these laws, exceeded its 0.01 rad tolerance "
            "(largest value) under lexqp (position) 1.55 rad: translation and rotation were "
            "not decoupled") in s
    assert ("under heading priority, where it is the high-priority task, e_phi left its 0.01 "
            "rad tolerance too: sigma (heading) 0.05 rad") in s
    assert "it stayed within its tolerance under exact (position)" in s
    # within the tolerance everywhere: decoupled, the tolerance stated
    held = [_row("exact", "position", "position_only", 1.4, 0.0, 1.4, 0.008)]
    [s] = decoupling_findings(held, 0.01, 0.01)
    assert s.endswith("no law let e_phi leave its 0.01 rad tolerance (translation and "
                      "rotation stayed decoupled).")
    # both tasks disturbed: no decoupling statement at all
    assert decoupling_findings([_row("exact", "position", "paper", 1.4, 1.57, 1.4, 1.6)],
                               0.01, 0.01) == []


def _twins(growth_slip: float, growth_dry: float, label: str = "exact") -> list[Row]:
    common = {"lowlevel": "pid", "feedback": "truth"}
    return [_row(label, "position", "paper", 1.4, 1.57, 1.4 + growth_slip, 1.57, "mujoco",
                 plant_type="mujoco", slip_rms=0.002, slip_peak=0.01, **common),
            _row(label, "position", "paper", 1.4, 1.57, 1.4 + growth_dry, 1.57, "dynamic",
                 plant_type="dynamic", slip_rms=math.nan, **common)]


def test_slip_growth_verdict_follows_the_counts_with_and_without_slip() -> None:
    [s] = slip_growth(_twins(0.02, 0.0))
    assert ("e_r grows by at least 1 cm above its start in 1 runs with slip and 0 without; "
            "slip changes the growth by +20.0 mm") in s
    assert s.endswith("it grows only where the wheels slip, so slip explains it in these runs.")
    [s] = slip_growth(_twins(0.02, 0.015))
    assert s.endswith("every run that grows it with slip grows it without slip too, so slip "
                      "does not explain it.")
    [s] = slip_growth(_twins(0.001, 0.0))
    assert "neither plant grows it by 1 cm" in s
    [s] = slip_growth(_twins(0.02, 0.0) + _twins(0.02, 0.02, label="lexqp"))
    assert s.endswith("slip alone explains it in 1 of the 2 runs; in 1 it grows by 1 cm "
                      "without slip.")
    assert slip_growth(_twins(0.02, 0.0)[:1]) == []  # no twin on the no-slip plant


def _metric_row(i: int, prio: str, ts: float, plant: str) -> Row:
    r = _row(f"law{i % 3}", prio, f"start{i}", 1.0, 1.0, 1.0, 1.0, plant)
    r.update(settle_position=ts, settle_heading=2 * ts, first=prio, order=prio,
             iae_position=ts, iae_heading=0.5, growth_e_r=0.001 * i, saturated_fraction=0.5,
             fallbacks=0, cmd_time_median=1e-5, error="")
    return r


def test_long_tables_go_to_csv_and_the_pdf_keeps_medians_and_extremes() -> None:
    rows = [_metric_row(i, "position", float(i + 1), "a" if i < 21 else "b")
            for i in range(42)]
    rows[5]["settle_position"] = math.nan
    assert tb.is_long(tb.metrics_tables(rows))
    every = tb.scenario_metrics_table(rows)
    parsed = list(csv.reader(io.StringIO(tb.table_csv(every))))
    assert parsed[0][:6] == ["robot", "reference", "initial", "plant", "law", "priority"]
    assert len(parsed) == 43 and parsed[6][6] == "never"
    medians = tb.group_medians_table(rows)
    by = {r[0]: r for r in medians.rows}
    assert set(by) == {"law law0 (position)", "law law1 (position)", "law law2 (position)",
                       "initial " + "start0", *(f"initial start{i}" for i in range(42)),
                       "plant a", "plant b"}
    # plant a: starts 0..20, ts = 1..21 without start 5 (never): median of the other 20
    assert by["plant a"][1:5] == ["21", "21/21", "1", "11.50"]
    extremes = tb.extreme_runs_table(rows, n=2)
    assert [(r[0], r[2]) for r in extremes.rows] == [("latest", "start5"), ("latest", "start41"),
                                                     ("soonest", "start0"),
                                                     ("soonest", "start1")]


def test_the_hatched_boxes_are_the_heading_priority_ones_as_the_key_says() -> None:
    rows = []
    for k, (label, prio) in enumerate([("sigma", "position"), ("sigma", "heading"),
                                       ("exact", "position"), ("exact", "heading")]):
        for i in range(5):
            rows.append({"run_id": f"{k}.{i}", "label": label, "priority": prio,
                         "initial": f"random{i}", "status": "ok",
                         "settle_position": 1.0 + i + k, "settle_heading": 2.0 + i})
    styles = variant_styles((r["label"], r["priority"]) for r in rows)
    res = SimpleNamespace(name="t", has_series=lambda run_id: False)
    [fig] = random_pages(res, ("r", "c", "random", "kinematic"), rows, styles)  # type: ignore[arg-type]
    variants = list(dict.fromkeys((r["label"], r["priority"]) for r in rows))
    for ax in fig.axes:
        boxes = [p for p in ax.patches if isinstance(p, PathPatch)]
        assert len(boxes) == len(variants)
        for box, (label, prio) in zip(boxes, variants, strict=True):
            assert box.get_hatch() == HATCH.get(prio, "")
            assert to_hex(box.get_facecolor()[:3]) == styles[(label, prio)]["color"]
            if box.get_hatch():  # hatch lines visible on the fill
                assert to_hex(box.get_hatchcolor()[:3]) != to_hex(box.get_facecolor()[:3])
    [legend] = fig.legends
    key = {t.get_text(): h for t, h in zip(legend.get_texts(), legend.legend_handles,
                                           strict=True)}
    assert isinstance(key["heading priority"], Patch)
    assert key["heading priority"].get_hatch() == "///"
    assert not key["position priority"].get_hatch()


def test_recorded_commands_name_no_folder_of_this_machine(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from qpguide.reporting.appendix_pages import _no_machine_paths
    from qpguide.util.provenance import command_line, invoked_as

    monkeypatch.chdir(tmp_path)
    with invoked_as(["run", str(tmp_path / "studies" / "s.toml"), "-o", "/elsewhere/out"]):
        assert command_line() == "qpguide run studies/s.toml -o /elsewhere/out"
    assert not command_line().startswith("/")
    assert _no_machine_paths("qpguide run s.toml -o /elsewhere/out") == (
        "qpguide run s.toml -o .../out")
    assert _no_machine_paths(None) == "an earlier qpguide"
