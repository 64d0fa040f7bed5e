"""Every page of the report of a small real study is readable: no text overlaps another,
crosses an axes' frame or leaves the page (tests/text_check.py); the checker
itself finds deliberate defects, so the page test cannot pass vacuously."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.colors
import numpy as np
import pytest
from matplotlib.figure import Figure

from qpguide.reporting import scenario_pages as sp
from qpguide.reporting import tables as tb
from qpguide.reporting.results import Results
from qpguide.reporting.style import RC, family_of, math_symbol, variant_styles
from qpguide.reporting.summary_pages import contents_fit, contents_pages, summary_pages
from qpguide.reporting.timeseries import time_window, transient_end
from qpguide.studies.runner import run_study
from qpguide.studies.schema import load_study
from tests.report_pages import report_pages
from tests.text_check import describe, text_items, text_problems

ROOT = Path(__file__).resolve().parents[1]


def _small_paper_study(tmp: Path) -> Path:
    """studies/paper_fig4.toml, shorter and with fewer runs, plus random initial conditions."""
    text = (ROOT / "studies" / "paper_fig4.toml").read_text(encoding="utf-8")
    edits = [
        (r'robots = \["\.\./models/volksbot\.toml"\]',
         f'robots = ["{(ROOT / "models" / "volksbot.toml").as_posix()}"]'),
        (r"\nduration = [0-9.]+", "\nduration = 10.0"),
        (r"\ndt = [0-9.]+", "\ndt = 0.02"),
        # the kinematic plant for every law, the contact plant for one
        (r"\nplants = \[.*?\n\]", '\nplants = [\n  "kinematic",\n  { name = "mujoco_pid", '
         'plant = "mujoco", lowlevel = "pid", controllers = ["sigma"] },\n]'),
        (r"\[\[initial\]\]\nname = \"position_only\".*", ""),
    ]
    for pattern, repl in edits:
        text, n = re.subn(pattern, lambda _m, r=repl: r, text, count=1, flags=re.S)
        assert n == 1, f"studies/paper_fig4.toml changed: {pattern!r} not found"
    text += ("\n[random_initial]\ncount = 2\nseed = 3\nposition_error = [0.5, 1.5]\n"
             "heading_error_deg = [30.0, 150.0]\n")
    study = tmp / "small_fig4.toml"
    study.write_text(text, encoding="utf-8")
    return study


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Results:
    tmp = tmp_path_factory.mktemp("figures")
    run_study(load_study(_small_paper_study(tmp)), tmp / "results", jobs=2, progress=False)
    return Results(tmp / "results")


def _pages(res: Results) -> Iterator[tuple[str, Figure]]:
    """Every page of the report, and the error-phase page of every named scenario."""
    with matplotlib.rc_context(RC):  # type: ignore[arg-type]
        toc: list[tuple[str, int]] = []
        yield from report_pages(res, toc)
        # the front pages as write_report lays them out: summary, then the contents
        front, free = summary_pages(res)
        entries = [("Summary", 0), ("Contents", len(front)), *toc]
        shared = len(front) == 2 and contents_fit(len(entries), free)
        contents = contents_pages(res, entries, front[-1] if shared else None, free)
        for fig in [*front, *contents]:
            yield "summary", fig
        styles = variant_styles(tb.variant(r) for r in res.rows)
        scenarios: dict[Any, list[dict[str, Any]]] = {}
        for r in res.rows:
            scenarios.setdefault(tb.scenario_of(r), []).append(r)
        for key, rows in scenarios.items():
            if key[2] != "random":
                fig = sp.phase_page(res, key, rows, styles)
                if fig is not None:
                    yield "phase", fig


FIGURE_SECTIONS = {"robot", "scenario", "random", "phase"}
"""Pages drawn by the figure modules (robot_figure, timeseries, scenario_pages); the other
sections (title, summary, tables, findings, appendix) come from the page modules."""


@pytest.fixture(scope="module")
def problems(results: Results) -> dict[str, list[str]]:
    """The readability problems of every page, by section (empty list: a clean page)."""
    out: dict[str, list[str]] = {}
    for i, (section, fig) in enumerate(_pages(results), 1):
        with matplotlib.rc_context(RC):  # type: ignore[arg-type]
            assert text_items(fig), f"page {i} ({section}) has no text at all"
            found = text_problems(fig)
        title = fig.texts[0].get_text() if fig.texts else ""
        out.setdefault(section, [])
        if found:
            out[section].append(f"page {i} ({section}, {title!r}):\n  "
                                + describe(found).replace("\n", "\n  "))
    return out


def test_figure_pages_have_no_overlapping_crossing_or_clipped_text(
        problems: dict[str, list[str]]) -> None:
    assert FIGURE_SECTIONS <= set(problems), sorted(problems)
    bad = [p for s in FIGURE_SECTIONS for p in problems[s]]
    assert not bad, "\n".join(bad)


def test_other_pages_have_no_overlapping_crossing_or_clipped_text(
        problems: dict[str, list[str]]) -> None:
    others = set(problems) - FIGURE_SECTIONS
    assert others, "the report has no title, table or findings pages"
    bad = [p for s in sorted(others) for p in problems[s]]
    assert not bad, "\n".join(bad)


def test_scenario_pages_compare_laws_in_small_multiples(results: Results) -> None:
    styles = variant_styles(tb.variant(r) for r in results.rows)
    key = next(tb.scenario_of(r) for r in results.rows
               if r["initial"] == "paper" and r["plant"] == "kinematic")
    rows = [r for r in results.rows if tb.scenario_of(r) == key]
    families = list(dict.fromkeys(family_of(r["controller"], r["priority"]) for r in rows))
    with matplotlib.rc_context(RC):  # type: ignore[arg-type]
        fig = sp.paths_page(results, key, rows, styles)
        assert fig is not None
        # a row of paths and two rows of errors, one column per family
        assert len(fig.axes) == 3 * len(families)
        titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
        assert [t.split(":")[0] for t in titles] == families
        # each panel draws the laws of one family (the others only as grey context)
        names = {st["label"] for st in styles.values()}
        members: dict[str, set[str]] = {}
        for r in rows:
            members.setdefault(family_of(r["controller"], r["priority"]), set()).add(
                styles[tb.variant(r)]["label"])
        for ax in fig.axes:
            drawn = {ln.get_label() for ln in ax.get_lines()} & names
            assert any(drawn <= m for m in members.values()) and drawn, drawn
        # the time axis is cut from the data: past every settling time, before the end
        sims = [results.run(r["run_id"]) for r in rows if r["status"] == "ok"]
        t_end = float(sims[0].t[-1])
        settle = max(r[c] for r in rows for c in ("settle_position", "settle_heading")
                     if np.isfinite(r[c]))
        t1 = fig.axes[1].get_xlim()[1]
        assert settle < t1 <= t_end
        phase = sp.phase_page(results, key, rows, styles)
        assert phase is not None
        logs = [ax for ax in phase.axes if ax.get_visible() and ax.get_xscale() == "log"]
        assert len(logs) == len(families) and all(ax.get_yscale() == "log" for ax in logs)


def test_box_plot_medians_are_black(results: Results) -> None:
    styles = variant_styles(tb.variant(r) for r in results.rows)
    key = next(tb.scenario_of(r) for r in results.rows if r["initial_kind"] == "random")
    rows = [r for r in results.rows if tb.scenario_of(r) == key]
    with matplotlib.rc_context(RC):  # type: ignore[arg-type]
        fig = next(iter(sp.random_pages(results, key, rows, styles)))
    medians = [ln for ax in fig.axes for ln in ax.get_lines()
               if len(ln.get_xdata()) == 2 and ln.get_linewidth() > 1.5]
    assert medians and all(matplotlib.colors.to_hex(ln.get_color()) == "#000000"
                           for ln in medians)


def test_the_checker_finds_overlaps_clipping_and_texts_crossing_an_axes() -> None:
    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot()
    ax.set_title("a title")
    ax.text(0.5, 0.5, "first label", transform=ax.transAxes)
    ax.text(0.5, 0.5, "second label", transform=ax.transAxes)     # on top of the first
    ax.text(0.98, 0.2, "crossing the right spine", transform=ax.transAxes)
    fig.text(0.99, 0.5, "leaving the page on the right")
    kinds = {(p.kind, *(i.name.split("'")[1] for i in p.items)) for p in text_problems(fig)}
    assert ("overlap", "first label", "second label") in kinds
    assert ("outside", "leaving the page on the right") in kinds
    assert ("crosses axes", "crossing the right spine") in kinds


def test_the_checker_passes_a_clean_figure_and_counts_a_legend_as_one_box() -> None:
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    for k in range(4):
        ax.plot([0, 1], [k, k + 1], label=f"line {k}")
    ax.legend(loc="upper left")
    ax.set_xlabel("$t$ [s]")
    ax.set_ylabel(math_symbol("phidot_d"))
    assert text_problems(fig) == []
    fig.legend(["covering the x label"], loc="lower center", bbox_to_anchor=(0.5, 0.0))
    assert any(p.kind == "overlap" for p in text_problems(fig))


def test_symbols_and_time_window_from_data() -> None:
    assert math_symbol("Kphi e_phi") == r"$K_{\phi}\,e_{\phi}$"
    assert math_symbol("rdot_d") == r"$\dot{r}_{d}$"
    assert math_symbol("qdot_max") == r"$\dot{q}_{\max}$"
    assert family_of("clip", "none") == family_of("scale", "none")
    assert family_of("mpc", "position") == family_of("mpc", "heading") == "mpc"
    assert time_window(30.0, 15.0) == (20.0, True)
    assert time_window(30.0, 26.0) == (30.0, False)

    class _Run:
        t = np.linspace(0.0, 10.0, 1001)
        e_r = np.where(t < 3.0, 1.0, 1e-4)
        e_phi = np.where(t < 1.0, 0.5, 0.0)

    assert transient_end([_Run()]) == pytest.approx(3.0, abs=0.02)  # type: ignore[list-item]
