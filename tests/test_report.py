"""The PDF report: reproducible bytes, its sections, its numbers, findings from the table."""

from __future__ import annotations

import ast
import hashlib
import math
from pathlib import Path
from typing import Any

import pytest

from qpguide.errors import StudyError
from qpguide.reporting import tables as tb
from qpguide.reporting import write_report
from qpguide.reporting.findings import findings
from tests.factories import (
    PAPER_CIRCLE,
    ROOT,
    TOLERANCES,
    finished_results,
    laws,
    random_initial,
    read_csv,
    study_preamble,
)

STUDY = (study_preamble("report_study", "paper scenario, short: sigma against scale and exact",
                        duration=20.0, priorities=("position", "heading"))
         + TOLERANCES + laws("scale", "sigma", "exact") + PAPER_CIRCLE + random_initial(3, 7))


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return finished_results(tmp_path_factory.mktemp("report"), STUDY)


@pytest.fixture(scope="module")
def report(results: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    pdf = tmp_path_factory.mktemp("pdf") / "r.pdf"
    info = write_report(results, pdf)
    return pdf, info


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_same_results_give_the_byte_identical_pdf(results: Path, report: tuple[Path, Any],
                                                   tmp_path: Path) -> None:
    pdf, _ = report
    again = write_report(results, tmp_path / "again.pdf")
    assert _sha(again.path) == _sha(pdf)


def test_pages_and_sections(report: tuple[Path, Any]) -> None:
    pypdf = pytest.importorskip("pypdf")
    pdf, info = report
    reader = pypdf.PdfReader(pdf)
    assert len(reader.pages) == info.pages
    # summary (+ contents), robot, a named scenario x 3 pages, random: box plots +
    # envelopes, tables, findings, the conservatism step, the appendix
    assert info.sections[0] == "summary"
    assert "contents" in info.sections[:3] or info.sections[:2] == ["summary", "summary"]
    assert info.sections.index("robot") < info.sections.index("scenario")
    assert info.sections.count("scenario") == 4
    assert info.sections.count("random") == 2
    order = [s for i, s in enumerate(info.sections) if s not in info.sections[:i]]
    assert order[-5:] == ["random", "table", "findings", "gap", "appendix"]
    meta = reader.metadata
    assert meta is not None and meta.title == "qpguide study report: report_study"
    assert meta.creation_date is not None


def test_contents_and_outline_point_at_their_pages(report: tuple[Path, Any]) -> None:
    """Every outline entry is on the contents page with its page number, and the page it
    points at carries the entry's heading."""
    pypdf = pytest.importorskip("pypdf")
    pdf, info = report
    reader = pypdf.PdfReader(pdf)
    entries = [(o.title, reader.get_destination_page_number(o)) for o in reader.outline]
    titles = [t for t, _ in entries]
    assert titles[:2] == ["Summary", "Contents"]
    for needed in ("Robot 'volksbot': geometry, Lemma 1, feasible twists", "Comparison tables",
                   "Findings (generated from the metrics table)", "Appendix A: the study as run",
                   "Appendix C: provenance"):
        assert needed in titles, needed
    contents = next(i for t, i in entries if t == "Contents")
    toc_text = " ".join(reader.pages[contents].extract_text().split())
    for title, index in entries:
        assert f"{title} {index + 1}" in toc_text, title
        if title.startswith(("Robot '", "Comparison", "Findings", "Appendix")):
            page_text = " ".join(reader.pages[index].extract_text().split())
            assert title.split(":")[0] in page_text, title
    assert [i for _, i in entries] == sorted(i for _, i in entries)


def test_summary_states_the_numbers_of_the_metrics_table(results: Path,
                                                         report: tuple[Path, Any]) -> None:
    """Page 1-2 carry the headline numbers, read from metrics.csv."""
    pypdf = pytest.importorskip("pypdf")
    pdf, info = report
    reader = pypdf.PdfReader(pdf)
    n = info.sections.count("summary")
    text = " ".join(" ".join(p.extract_text() for p in reader.pages[:n]).split())
    rows = read_csv(results / "metrics.csv")
    assert f"{len(rows)} runs ({len(rows)} succeeded)" in text
    sigma = next(r for r in rows if r["label"] == "sigma" and r["priority"] == "position"
                 and r["initial"] == "paper")
    assert f"sigma {sigma['settle_position']:.2f} s against" in text
    assert f"sigma (position) {sigma['bound_use_saturated']:.2f}" in text
    tested = [r for r in rows if r["label"] == "sigma" and r["priority"] == "position"
              and tb.observed_order(r) != "undisturbed"]
    first = sum(r["first"] == "position" for r in tested)
    assert f"sigma {first} of {len(tested)}" in text
    # the method is cited from the project's own documentation, nothing outside the clone
    full = " ".join(" ".join(p.extract_text() for p in reader.pages).split())
    assert "docs/method.md" in full and "../" not in full


def test_solver_table_flags_command_times_beyond_the_period() -> None:
    def row(label: str, p99: float) -> dict[str, Any]:
        return {"run_id": label, "robot": "r", "reference": "c", "initial": "p",
                "initial_kind": "named", "plant": "kinematic", "label": label,
                "controller": label, "priority": "position", "status": "ok", "error": "",
                "fallbacks": 0, "n_warnings": 0, "cmd_time_median": 1e-3,
                "cmd_time_p99": p99, "wall_time": 1.0}

    rows = [row("fast", 0.0099), row("slow", 0.0105), row("edge", 0.01)]
    table = tb.solver_table(rows, period=0.01)
    assert table.highlight == [1]
    assert "exceeds the guidance period (10 ms)" in table.note
    assert tb.solver_table(rows).highlight == []
    lines = tb.to_text(table).splitlines()
    assert lines[4].rstrip().endswith("!!") and not lines[3].rstrip().endswith("!!")


def _text(pdf: Path) -> str:
    pypdf = pytest.importorskip("pypdf")
    return "\n".join(page.extract_text() for page in pypdf.PdfReader(pdf).pages)


def test_pdf_text_holds_the_sections_and_the_numbers_of_the_table(
        results: Path, report: tuple[Path, Any]) -> None:
    text = _text(report[0])
    for heading in ("Study 'report_study': summary", "Findings in numbers", "Contents",
                    "Appendix A: the study as run", "Appendix C: provenance",
                    "Robot 'volksbot'", "Lemma 1", "Paths and errors", "Wheel speeds against",
                    "Task weights and capacities", "Settling times over 3 random",
                    "Feasibility of the references", "Convergence order over all runs",
                    "Solver time and fallbacks", "Findings", "numpy"):
        assert heading in text, heading
    rows = read_csv(results / "metrics.csv")
    sigma = next(r for r in rows if r["label"] == "sigma" and r["priority"] == "position"
                 and r["initial"] == "paper")
    for key in ("settle_position", "settle_heading", "iae_position"):
        assert f"{sigma[key]:.2f}" in text, key
    assert f"{sigma['max_bound_ratio']:.3f}" in text


def test_findings_state_counts_from_the_rows() -> None:
    def row(label: str, prio: str, first: str, ts_p: float, ts_h: float, ratio: float,
            initial: str = "paper", growth_phi: float = 0.0, peak_phi: float = 1.0,
            fallbacks: int = 0) -> dict[str, Any]:
        return {"run_id": f"{label}.{prio}.{initial}", "robot": "r", "reference": "c",
                "initial": initial, "initial_kind": "named", "plant": "kinematic",
                "label": label, "controller": label, "priority": prio, "status": "ok",
                "error": "", "first": first, "settle_position": ts_p, "settle_heading": ts_h,
                "max_bound_ratio": ratio, "growth_e_phi": growth_phi, "peak_e_phi": peak_phi,
                "growth_e_r": 0.0, "peak_e_r": 1.0, "fallbacks": fallbacks}

    rows = [row("sigma", "position", "position", 3.0, 5.0, 1.0),
            row("sigma", "position", "heading", 6.0, 5.0, 1.0, initial="other"),
            row("sigma", "position", "heading", 6.0, 0.0, 0.9, initial="pos_only",
                peak_phi=0.0),
            row("clip", "none", "position", 2.0, 4.0, 1.0, initial="pos_only",
                growth_phi=0.3, peak_phi=0.3, fallbacks=2),
            row("unsat", "none", "heading", 1.0, 0.5, 3.5)]
    text = "\n".join(s for _, ss in findings(rows, [], 0.01, 0.01) for s in ss)
    # the position_only run does not test the order: 1 of 2, not 1 of 3
    assert "sigma (position): the position error settled first in 1 of 2 runs" in text
    assert "unsat exceeded the wheel-speed limit in 1 of 1 runs (max |qdot|/qdot_max = 3.500)" \
        in text
    assert ("initial 'pos_only', kinematic plant: only the position was disturbed; e_phi, not "
            "the high-priority task of these laws, exceeded its 0.01 rad tolerance (largest "
            "value) under clip 0.3 rad: translation and rotation were not decoupled; it stayed "
            "within its tolerance under sigma (position).") in text
    assert "clip: 2 solver fallbacks in 1 of 1 runs." in text
    order = tb.order_table(rows)
    sigma = next(r for r in order.rows if r[0] == "sigma")
    assert sigma[-2:] == ["1", "1 of 2"]


def test_contact_findings_compare_the_traction_aware_laws_on_the_same_scenarios() -> None:
    def row(label: str, initial: str, slip: float, ts_p: float, first: str = "position",
            feedback: str = "truth", final: float = 0.001, ts_h: float = 8.0,
            peak: float = 1.0) -> dict[str, Any]:
        return {"run_id": f"{label}.{initial}.{feedback}", "robot": "r", "reference": "c",
                "initial": initial, "initial_kind": "named", "plant": f"mujoco_{feedback}",
                "plant_type": "mujoco", "feedback": feedback, "label": label,
                "controller": label.removesuffix("_traction"), "priority": "position",
                "status": "ok", "error": "", "first": first, "settle_position": ts_p,
                "settle_heading": ts_h, "max_bound_ratio": 1.0, "growth_e_phi": 0.0,
                "peak_e_phi": 1.0, "growth_e_r": 0.002, "peak_e_r": 2.0, "fallbacks": 0,
                "slip_rms": slip, "slip_peak": 10 * slip, "traction_peak": peak,
                "final_e_r": final, "iae_position": 1.0, "iae_heading": 1.0,
                "saturated_fraction": 0.1, "cmd_time_median": 1e-5}

    rows = [row("lexqp", "a", 0.020, 6.0), row("lexqp_traction", "a", 0.005, 6.2, peak=0.9),
            row("lexqp", "b", 0.010, 5.0), row("lexqp_traction", "b", 0.004, 5.1),
            row("lexqp", "c", 0.010, 5.0, ts_h=0.0, first="heading"),
            row("lexqp_traction", "c", 0.002, 5.1, ts_h=0.0, first="heading"),
            row("lexqp", "a", 0.02, math.nan, "unsettled", "odometry", final=0.08),
            row("lexqp", "b", 0.02, 7.0, "position", "odometry", final=0.002)]
    text = "\n".join(s for _, ss in findings(rows, [], 0.01, 0.01) for s in ss)
    # ratios 0.25, 0.4, 0.2: median 0.25; settling +0.2, +0.1, +0.1: median +0.1;
    # scenario c leaves the heading undisturbed, so it does not count for the order
    assert ("lexqp_traction (position) against lexqp (position) on the same 3 scenarios: "
            "slip rms x 0.25 (median), high-priority settling +0.10 s (median); the position "
            "error settled first in 2 of the 2 that test the order") in text
    assert ("feedback 'odometry': the high-priority error (true pose) settled first in 1 of 2 "
            "runs that test the order; in 1 of them the true errors did not both "
            "settle") in text
    assert "41.0 mm (median), 80.0 mm (largest)" in text
    # a wheel at the friction limit shades the row even within the wheel-speed bound
    assert tb.traction_exceeded(rows[0]) and not tb.traction_exceeded({**rows[0],
                                                                     "traction_peak": 0.9})
    # each plant's own rule: contact physics slips at SLIPPING_RATIO, the no-slip plant
    # only above 1
    from qpguide.sim.plants.mujoco_ import SLIPPING_RATIO

    contact = {**rows[0], "traction_peak": SLIPPING_RATIO}
    assert tb.traction_exceeded(contact)
    assert not tb.traction_exceeded({**contact, "traction_peak": SLIPPING_RATIO - 1e-6})
    no_slip = {**rows[0], "plant_type": "dynamic", "slip_rms": math.nan, "traction_peak": 1.0}
    assert not tb.traction_exceeded(no_slip)
    assert tb.traction_exceeded({**no_slip, "traction_peak": 1.0 + 1e-9})
    assert tb.traction_exceeded({**no_slip, "traction_peak": math.inf})  # a wheel lifted
    table = tb.metrics_tables(rows)[0]
    assert "initial 'a'" in table.title and "mujoco_truth" in table.title
    assert table.highlight == [0]


def test_contact_findings_pair_only_true_twins() -> None:
    """A contact-physics run is compared with the dynamic run of the same scenario, law and
    low-level loop; a second reference is its own scenario; an ambiguous twin is skipped."""
    def row(plant: str, plant_type: str, lowlevel: str, reference: str, iae: float,
            label: str = "sigma", peak: float = 0.5) -> dict[str, Any]:
        return {"run_id": f"{plant}.{reference}.{label}", "robot": "r", "reference": reference,
                "initial": "p", "initial_kind": "named", "plant": plant,
                "plant_type": plant_type, "lowlevel": lowlevel, "feedback": "truth",
                "label": label, "controller": label.removesuffix("_traction"),
                "priority": "position", "status": "ok", "error": "", "first": "position",
                "settle_position": 5.0, "settle_heading": 6.0, "max_bound_ratio": 1.0,
                "growth_e_phi": 0.0, "peak_e_phi": 1.0, "growth_e_r": 0.0, "peak_e_r": 1.0,
                "fallbacks": 0, "traction_peak": peak,
                "slip_rms": math.nan if plant_type == "dynamic" else 0.01,
                "slip_peak": math.nan if plant_type == "dynamic" else 0.1,
                "final_e_r": 0.001, "iae_position": iae, "iae_heading": 1.0,
                "saturated_fraction": 0.1, "cmd_time_median": 1e-5}

    rows = [row("mj_pid", "mujoco", "pid", "c", 1.00), row("mj_ct", "mujoco", "computed_torque",
                                                          "c", 1.00),
            row("dyn_pid", "dynamic", "pid", "c", 1.01),
            row("dyn_ct", "dynamic", "computed_torque", "c", 1.50),
            # reference d: two dynamic pid plants, no single twin
            row("mj_pid", "mujoco", "pid", "d", 1.00), row("dyn_pid", "dynamic", "pid", "d", 9.0),
            row("dyn_pid2", "dynamic", "pid", "d", 9.0),
            # traction-aware pairs on two references: 2 scenarios, not 1 (as when keyed without it)
            row("mj_pid", "mujoco", "pid", "c", 1.0, "sigma_traction"),
            row("mj_pid", "mujoco", "pid", "d", 1.0, "sigma_traction")]
    text = "\n".join(s for _, ss in findings(rows, [], 0.01, 0.01) for s in ss)
    # pid with pid (0.01), computed torque with computed torque (0.50); d not compared
    assert ("Below the traction limit (2 runs where no wheel slipped on either plant) the "
            "no-slip dynamic plant and contact physics differ by at most 0.5000 m s") in text
    assert "sigma_traction (position) against sigma (position) on the same 2 scenarios" in text


def test_text_tables_are_aligned_and_flag_never_settled() -> None:
    base = {"run_id": "a", "robot": "r", "reference": "c", "initial": "p",
            "initial_kind": "named", "plant": "kinematic", "label": "sigma",
            "controller": "sigma", "priority": "heading", "status": "ok", "error": "",
            "settle_position": math.nan, "settle_heading": 1.5, "first": "unsettled",
            "iae_position": 1.0, "iae_heading": 0.5, "peak_e_r": 1.0, "growth_e_r": 0.0,
            "peak_e_phi": 1.0, "growth_e_phi": 0.0, "max_bound_ratio": 1.0,
            "saturated_fraction": 0.25, "fallbacks": 0, "cmd_time_median": 5e-6}
    (table,) = tb.metrics_tables([base])
    text = tb.to_text(table)
    lines = text.splitlines()
    assert "never" in lines[3] and "25" in lines[3] and "5.0" in lines[3]
    assert len({len(line) for line in lines[1:]}) == 1


def test_reporting_reads_data_only() -> None:
    """No module of qpguide.reporting imports a controller, the simulator or the runner."""
    forbidden = ("qpguide.guidance", "qpguide.sim.simulate", "qpguide.sim.dynamic",
                 "qpguide.studies.execute", "qpguide.studies.runner", "qpguide.lowlevel")
    for path in (ROOT / "qpguide" / "reporting").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                assert not n.startswith(forbidden), f"{path.name} imports {n}"


def test_report_of_a_missing_folder_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(StudyError, match="results folder not found"):
        write_report(tmp_path / "nothing", tmp_path / "x.pdf")
    (tmp_path / "half").mkdir()
    with pytest.raises(StudyError, match="missing study.toml"):
        write_report(tmp_path / "half", tmp_path / "x.pdf")


def test_report_explains_the_conservatism_of_eq_34_at_one_step(results: Path,
                                                                report: tuple[Path, Any]) -> None:
    """The runner records, for each sigma run, the step where exact uses the most more of
    the bound; the report lays it out and the numbers agree with the record."""
    import json

    pypdf = pytest.importorskip("pypdf")
    pdf, info = report
    assert "gap" in info.sections
    rec = json.loads(next((results / "runs").glob("*.paper.*.sigma.position.json")).read_text())
    gap = rec["gap"]
    assert gap["exact_bound_use"] > gap["sigma_bound_use"]
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(pdf).pages)
    assert "Why the paper's law is conservative" in text
    assert f"{gap['sigma_bound_use']:.3f}" in text and "first gap at" in text
