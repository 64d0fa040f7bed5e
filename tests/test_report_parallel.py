"""The report drawn by several processes: the same pages, text and contents as drawn by one;
the share of the pages among the processes; the log-axis labels; the error envelopes read
one run at a time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from matplotlib.figure import Figure

from qpguide.cli import build_parser
from qpguide.errors import OptionError
from qpguide.reporting import scenario_pages as sp
from qpguide.reporting import tables as tb
from qpguide.reporting import write_report
from qpguide.reporting.pages import page_tasks
from qpguide.reporting.pdf import share_tasks
from qpguide.reporting.results import Results
from qpguide.reporting.style import RC, log_axis, power_label
from tests.factories import finished_results, four_run_study, random_initial
from tests.report_pages import report_pages

STUDY = (four_run_study("parallel_report", "clip and sigma, two named starts, two random")
         + random_initial(3, 5))


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return finished_results(tmp_path_factory.mktemp("parallel"), STUDY)


@pytest.fixture(scope="module")
def reports(results: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("pdfs")
    return {"serial": write_report(results, out / "serial.pdf", jobs=1),
            "parallel": write_report(results, out / "parallel.pdf", jobs=2),
            "again": write_report(results, out / "again.pdf", jobs=2),
            "three": write_report(results, out / "three.pdf", jobs=3)}


def _pages(pdf: Path) -> tuple[list[str], list[tuple[str, int]]]:
    pypdf = pytest.importorskip("pypdf")
    reader = pypdf.PdfReader(pdf)
    text = [" ".join(p.extract_text().split()) for p in reader.pages]
    outline = [(o.title, reader.get_destination_page_number(o)) for o in reader.outline]
    return text, outline


def test_parallel_report_has_the_pages_text_and_contents_of_the_serial_one(
        reports: dict[str, Any]) -> None:
    serial_text, serial_outline = _pages(reports["serial"].path)
    assert len(serial_text) == reports["serial"].pages > 10
    for name in ("parallel", "three"):
        text, outline = _pages(reports[name].path)
        assert reports[name].sections == reports["serial"].sections, name
        assert outline == serial_outline, name
        for i, (a, b) in enumerate(zip(serial_text, text, strict=True)):
            assert a == b, f"{name}: page {i + 1} differs"
    # the body pages are in order: each contents entry's page carries its title
    for title, index in serial_outline:
        if title.startswith(("Robot '", "Comparison", "Appendix")):
            assert title.split(":")[0] in serial_text[index], title


def test_parallel_report_is_reproducible(reports: dict[str, Any]) -> None:
    assert reports["parallel"].path.read_bytes() == reports["again"].path.read_bytes()


def test_report_pages_and_tasks_agree(results: Path, reports: dict[str, Any]) -> None:
    """report_pages (one process, no PDF) yields the body the PDF holds, with its contents."""
    res = Results(results)
    with matplotlib.rc_context(RC):  # type: ignore[arg-type]
        toc: list[tuple[str, int]] = []
        sections = [section for section, _ in report_pages(res, toc)]
    info = reports["serial"]
    front = len(info.sections) - len(sections)
    assert info.sections[front:] == sections
    _, outline = _pages(info.path)
    assert [(t, i + front) for t, i in toc] == outline[2:]
    kinds = [t.kind for t in page_tasks(res)]
    assert kinds[0] == "robot" and kinds[-1] == "provenance"
    assert kinds.count("random") == 1 and kinds.count("paths") == 2


def test_jobs_below_one_is_refused(results: Path, tmp_path: Path) -> None:
    with pytest.raises(OptionError, match="--jobs"):
        write_report(results, tmp_path / "r.pdf", jobs=0)


def test_report_verb_takes_jobs() -> None:
    args = build_parser().parse_args(["report", "folder", "--jobs", "3"])
    assert args.jobs == 3
    with pytest.raises(SystemExit):
        build_parser().parse_args(["report", "folder", "--jobs", "0"])


@given(st.lists(st.floats(0.0, 20.0), max_size=40), st.integers(1, 5))
def test_share_tasks_covers_every_task_once_and_balances(costs: list[float],
                                                         jobs: int) -> None:
    shares = share_tasks(costs, jobs)
    flat = [i for s in shares for i in s]
    assert sorted(flat) == list(range(len(costs)))
    assert len(shares) <= jobs and all(s == sorted(s) and s for s in shares)
    assert share_tasks(costs, jobs) == shares
    if shares:
        loads = [sum(costs[i] for i in s) for s in shares]
        # greedy longest-first: no share exceeds the mean by more than one task
        assert max(loads) <= sum(costs) / jobs + max(costs) + 1e-9


def test_share_tasks_exact_split() -> None:
    assert share_tasks([3.0, 1.0, 1.0, 1.0], 2) == [[0], [1, 2, 3]]
    assert share_tasks([1.0, 2.0, 3.0, 4.0], 2) == [[0, 3], [1, 2]]
    assert share_tasks([1.0, 1.0], 4) == [[0], [1]]
    assert share_tasks([], 3) == []


def test_power_labels() -> None:
    assert [power_label(x) for x in (1e-5, 1e-3, 1.0, 10.0, 2e-3, 500.0)] == [
        "10\u207b\u2075", "10\u207b\u00b3", "10\u2070", "10\u00b9",
        "2\u00b710\u207b\u00b3", "5\u00b710\u00b2"]
    assert power_label(0.0) == "" and power_label(float("nan")) == ""


def test_log_axis_has_decade_labels_in_text_and_no_minor_ticks() -> None:
    fig = Figure()
    ax = fig.add_subplot()
    ax.semilogy([0.0, 1.0], [1e-5, 1.0])
    log_axis(ax.yaxis)
    fig.canvas.draw()
    assert ax.yaxis.get_minor_locator()() == []
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert "10\u207b\u00b3" in labels and not any("$" in s for s in labels)
    narrow = fig.add_subplot(2, 1, 2)
    narrow.semilogy([0.0, 1.0], [0.03, 0.3])
    log_axis(narrow.yaxis)
    fig.canvas.draw()
    ticks = [v for v in narrow.get_yticks() if 0.03 <= v <= 0.3]
    assert np.allclose(ticks, [0.05, 0.1, 0.2])


def test_error_envelopes_read_the_runs_one_at_a_time(results: Path) -> None:
    res = Results(results)
    rows = [r for r in res.rows if tb.scenario_of(r)[2] == "random"
            and r["label"] == "sigma"]
    assert len(rows) == 3
    t, e_r, abs_e_phi, event = sp._error_series(res, rows, (0.01, 0.01))
    assert not res._runs  # every series released
    sims = [res.run(r["run_id"]) for r in rows]
    np.testing.assert_array_equal(t, sims[0].t)
    np.testing.assert_array_equal(e_r, np.array([s.e_r for s in sims]))
    np.testing.assert_array_equal(abs_e_phi, np.array([np.abs(s.e_phi) for s in sims]))
    settle = [float(r[c]) for r in rows for c in ("settle_position", "settle_heading")]
    assert event == sp.transient_end(sims, settle, (0.01, 0.01))
