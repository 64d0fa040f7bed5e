"""The convergence order a run tests: decided only when both errors start well outside
their tolerances (qpguide.metrics.decided_order, [tolerances] order_margin)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from qpguide.errors import OptionError, StudyError
from qpguide.metrics import ORDER_MARGIN, TRIVIAL, decided_order
from qpguide.reporting import tables as tb
from qpguide.results.table import with_order
from qpguide.studies.schema import load_study

ROOT = Path(__file__).resolve().parents[1]


def test_an_error_starting_within_the_margin_makes_the_run_trivial() -> None:
    # 0.0999 rad is within 10 tolerances of 0.01 rad: trivial, whatever settled first
    assert decided_order("heading", 1.0, 0.0999, 0.01, 0.01) == TRIVIAL
    assert decided_order("heading", 1.0, 0.1, 0.01, 0.01) == "heading"  # at the margin
    assert decided_order("position", 0.0999, 1.0, 0.01, 0.01) == TRIVIAL
    assert decided_order("unsettled", 2.0, 2.0, 0.01, 0.01) == "unsettled"
    # margin 1: only an error that starts within its tolerance
    assert decided_order("heading", 1.0, 0.011, 0.01, 0.01, margin=1.0) == "heading"
    assert decided_order("heading", 1.0, 0.009, 0.01, 0.01, margin=1.0) == TRIVIAL
    assert ORDER_MARGIN == 10.0
    with pytest.raises(OptionError, match="order_margin"):
        decided_order("heading", 1.0, 1.0, 0.01, 0.01, margin=0.5)


def _row(first: str, e_r0: float, e_phi0: float, status: str = "ok") -> dict[str, Any]:
    return {"run_id": f"{first}{e_r0}{e_phi0}", "robot": "r", "reference": "c",
            "initial": "a", "initial_kind": "random", "plant": "kinematic",
            "label": "sigma", "controller": "sigma", "priority": "position", "status": status,
            "error": "", "first": first, "settle_position": 5.0, "settle_heading": 1.0,
            "peak_e_r": e_r0 + 0.5, "growth_e_r": 0.5, "peak_e_phi": e_phi0,
            "growth_e_phi": 0.0}


def test_rows_get_the_order_and_the_tables_count_trivial_runs_apart() -> None:
    rows = with_order([_row("heading", 1.0, 0.05), _row("heading", 1.0, 0.5),
                       _row("position", 1.0, 0.7), _row("position", 1.0, 0.7, "error")],
                      0.01, 0.01, 10.0)
    assert [r["order"] for r in rows] == [TRIVIAL, "heading", "position", ""]
    order = tb.order_table(rows[:3])
    (line,) = order.rows
    # position first, heading first, tie, unsettled, trivial, as expected
    assert line[3:] == ["1", "1", "0", "0", "1", "1 of 2"]
    # a larger margin makes the heading-first run trivial too
    wide = with_order(rows[:3], 0.01, 0.01, 60.0)
    assert [tb.observed_order(r) for r in wide] == [TRIVIAL, TRIVIAL, "position"]
    # a row built without the order falls back to "an error never left its tolerance"
    bare = {k: v for k, v in rows[1].items() if k != "order"}
    assert tb.observed_order(bare) == "heading"
    assert tb.observed_order({**bare, "settle_heading": 0.0}) == TRIVIAL


def test_order_margin_is_a_checked_study_field(tmp_path: Path) -> None:
    text = (ROOT / "studies" / "montecarlo.toml").read_text(encoding="utf-8")
    text = text.replace('robots = ["../models/', f'robots = ["{ROOT / "models"}/')
    assert "[tolerances]" in text
    good = tmp_path / "good.toml"
    good.write_text(text.replace("[tolerances]", "[tolerances]\norder_margin = 20.0"),
                    encoding="utf-8")
    assert load_study(good).order_margin == 20.0
    assert load_study(ROOT / "studies" / "montecarlo.toml").order_margin == ORDER_MARGIN
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[tolerances]", "[tolerances]\norder_margin = 0.5"),
                   encoding="utf-8")
    with pytest.raises(StudyError, match=r"bad\.toml: field .tolerances\.order_margin.: 0\.5 is "
                       r"outside 1\.\.1e\+06 \(fix: use 1"):
        load_study(bad)
