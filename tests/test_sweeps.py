"""Sweeps of a plant option in a study's plant list, and the findings stated along them."""

from __future__ import annotations

import math
from typing import Any

from qpguide.reporting.sweeps import plant_sweeps, sweep_findings, sweep_lines

CAMERA = {"plant": "dynamic", "lowlevel": "pid", "feedback": "odometry+camera",
          "camera_rate": 30.0}


def _study() -> dict[str, Any]:
    plants: list[Any] = ["kinematic", {"name": "base", **CAMERA}]
    plants += [{"name": f"start{v}", **CAMERA, "start_delay": v} for v in (0.2, 0.5)]
    plants += [{"name": f"lat{v}", **CAMERA, "actuation_delay": v} for v in (0.05, 0.1)]
    plants += [{"name": f"bw{v}", **CAMERA, "lowlevel_options": {"bandwidth": v}}
               for v in (0.5, 2.0, 30.0)]
    # The same start delay on another feedback is no point of the sweep above.
    plants.append({"name": "truth_start", "plant": "dynamic", "lowlevel": "pid",
                   "start_delay": 0.5})
    return {"plants": plants}


def _row(plant: str, growth: float, settle_p: float, settle_h: float,
         priority: str = "position") -> dict[str, Any]:
    return {"plant": plant, "status": "ok", "robot": "volksbot", "reference": "circle",
            "initial": "paper", "label": "sigma", "priority": priority,
            "growth_e_r": growth, "settle_position": settle_p, "settle_heading": settle_h}


def test_the_sweeps_of_a_plant_list_are_found_by_the_one_option_that_differs() -> None:
    sweeps = {s.option: s for s in plant_sweeps(_study())}
    assert set(sweeps) == {"start_delay", "actuation_delay", "lowlevel_options.bandwidth"}
    assert sweeps["start_delay"].plants == (("base", 0.0), ("start0.2", 0.2),
                                            ("start0.5", 0.5))
    assert sweeps["actuation_delay"].plants == (("base", 0.0), ("lat0.05", 0.05),
                                                ("lat0.1", 0.1))
    # An entry without a bandwidth has the model file's, which the study does not state.
    assert sweeps["lowlevel_options.bandwidth"].values == (0.5, 2.0, 30.0)
    assert "camera_rate=30.0" in sweeps["start_delay"].fixed


def test_findings_name_the_options_that_grow_the_error_while_both_errors_settle() -> None:
    rows = [_row("base", 0.001, 3.0, 4.0), _row("start0.2", 0.017, 3.5, 4.2),
            _row("start0.5", 0.043, 4.1, 4.6),
            _row("lat0.05", 0.004, 3.2, 4.1), _row("lat0.1", 0.03, math.nan, 4.4),
            _row("bw0.5", 0.0, 9.0, 9.5), _row("bw2.0", 0.0, 5.0, 6.0),
            _row("bw30.0", 0.001, 3.0, 4.0)]
    found = sweep_findings(_study(), rows)
    assert found[0] == ("Early growth of the position error (at least 1 cm) with both "
                        "errors settling is reproduced by: start_delay (from 0.2).")
    assert found[1] == ("Grows it only in runs where an error does not settle: "
                        "actuation_delay (from 0.1).")
    start = next(s for s in found if "over start_delay" in s)
    assert "grows by 1-43 mm" in start and "both errors settle in 3 of 3 runs" in start
    lat = next(s for s in found if "over actuation_delay" in s)
    assert "settle in 2 of 3 runs (not both at actuation_delay = 0.1)" in lat


def test_a_line_per_law_and_priority_in_order_of_the_option() -> None:
    sweep = next(s for s in plant_sweeps(_study()) if s.option == "start_delay")
    rows = [_row("start0.5", 0.04, 4.0, 5.0), _row("base", 0.0, 3.0, 4.0),
            _row("start0.2", 0.02, 3.5, 4.5), _row("base", 0.0, 6.0, 2.0, "heading"),
            _row("kinematic", 0.5, 1.0, 1.0)]
    lines = sweep_lines(sweep, rows)
    assert [ln.name for ln in lines] == ["sigma (position)", "sigma (heading)"]
    assert lines[0].x == (0.0, 0.2, 0.5) and lines[0].growth_e_r == (0.0, 0.02, 0.04)
    assert lines[1].x == (0.0,)
    assert sweep_findings({"plants": ["kinematic"]}, rows) == []
