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
         priority: str = "position", first: str = "") -> dict[str, Any]:
    return {"plant": plant, "status": "ok", "robot": "volksbot", "reference": "circle",
            "initial": "paper", "label": "sigma", "priority": priority,
            "first": first or priority,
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
    assert sweeps["start_delay"].fixed == "dynamic pid"


def test_findings_name_the_options_that_grow_the_error_while_both_errors_settle() -> None:
    """As in the paper's run: under position priority, settling in the priority's order."""
    rows = [_row("base", 0.001, 3.0, 4.0), _row("start0.2", 0.017, 3.5, 4.2),
            _row("start0.5", 0.043, 4.1, 4.6),
            _row("lat0.05", 0.012, 4.3, 4.1, first="heading"), _row("lat0.1", 0.03, math.nan, 4.4),
            _row("bw0.5", 0.02, 9.0, 9.5), _row("bw2.0", 0.0, 5.0, 6.0),
            _row("bw30.0", 0.001, 3.0, 4.0),
            # Under heading priority the position error grows anyway: not a finding.
            _row("base", 0.05, 9.0, 2.0, "heading"), _row("start0.2", 0.06, 9.5, 2.2, "heading"),
            _row("start0.5", 0.07, 9.9, 2.5, "heading")]
    found = sweep_findings(_study(), rows)
    assert found[0] == ("Under position priority, an early growth of the position error (at "
                        "least 1 cm where the nominal plant grows it by less) with both errors "
                        "settling, the high-priority one first, is reproduced by start_delay at "
                        "0.2, 0.5 s; lowlevel_options.bandwidth at 0.5 rad/s.")
    assert found[1] == ("It grows by 1 cm or more, but an error then never settles or the "
                        "other task settles first, at actuation_delay = 0.05, 0.1 s.")
    start = next(s for s in found if "(position), dynamic pid: start_delay" in s)
    assert start == ("sigma (position), dynamic pid: start_delay 0-0.5 s: e_r grows by 1-43 mm "
                     "after the start; both errors settle in 3 of 3 runs.")
    lat = next(s for s in found if "actuation_delay 0-0.1 s" in s)
    assert lat.endswith("both errors settle in 2 of 3 runs (not at 0.1; the other task first "
                        "at 0.05).")
    # Lines of the position priority come first.
    assert [s.split(",")[0] for s in found[2:]].index("sigma (heading)") == 3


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


def test_an_option_written_as_its_zero_default_joins_the_sweep() -> None:
    plants = [{"name": "base", **CAMERA},
              *({"name": f"lat{v}", **CAMERA, "actuation_delay": v, "start_delay": 0.0}
                for v in (0.05, 0.1))]
    sweep = next(s for s in plant_sweeps({"plants": plants}) if s.option == "actuation_delay")
    assert sweep.values == (0.0, 0.05, 0.1)
