"""Factories of standard robots, references and hypothesis strategies (shared by tests)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hypothesis import assume
from hypothesis import strategies as st

import qpguide
from qpguide.references import PathHeadingReference
from qpguide.results.table import parse_csv
from qpguide.robot.model import Robot, Wheel

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
INVALID = MODELS / "invalid"
STUDIES = ROOT / "studies"

PAPER_POSE0 = (-1.0, -1.0, math.pi / 2)
"""The paper study's initial pose: saturates the Volksbot for several seconds."""

WALL_TIME_COLUMNS = frozenset({"cmd_time_median", "cmd_time_p99", "wall_time"})
"""Columns that measure wall time: they differ between two executions of the same runs."""


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``metrics.csv``, with numbers as numbers (:func:`parse_csv`)."""
    with open(path, encoding="utf-8", newline="") as f:
        return parse_csv(f.read())


def study_preamble(name: str, description: str = "", duration: float = 1.0, dt: float = 0.02,
                   priorities: tuple[str, ...] | None = ("position",),
                   robot: str | Path = MODELS / "volksbot.toml") -> str:
    """The top of a test study file: name, robot (the Volksbot), duration, step, priorities
    (``None``: the default, both)."""
    prios = ", ".join(f'"{p}"' for p in priorities or ())
    return f"""
name = "{name}"
description = "{description}"
robots = ["{Path(robot).as_posix()}"]
duration = {duration}
dt = {dt}
""" + ("" if priorities is None else f"priorities = [{prios}]\n")


def laws(*names: str) -> str:
    """A ``[[controller]]`` table for each law of ``names``."""
    return "".join(f'[[controller]]\nname = "{n}"\n' for n in names)


TOLERANCES = "[tolerances]\nposition = 0.02\nheading = 0.02\n"
"""Position and heading tolerances of 2 cm and 0.02 rad."""

PAPER_CIRCLE = """[[reference]]
name = "circle"
type = "circle"
radius = 1.0
speed = 0.2
[[initial]]
name = "paper"
pose = [-1.0, -1.0, 90.0]
"""
"""The paper's circle (1 m at 0.2 m/s) and its start, ``[[initial]] paper``."""


def random_initial(count: int, seed: int, position_error: tuple[float, float] = (0.5, 1.5),
                   heading_error_deg: tuple[float, float] = (20.0, 120.0)) -> str:
    """A ``[random_initial]`` table."""
    return (f"[random_initial]\ncount = {count}\nseed = {seed}\n"
            f"position_error = {list(position_error)}\n"
            f"heading_error_deg = {list(heading_error_deg)}\n")


def four_run_study(name: str, description: str) -> str:
    """A study file of four short kinematic runs: clip and sigma (position priority) on the
    paper's circle, from the paper's start and from a start near the path."""
    return (study_preamble(name, description) + laws("clip", "sigma") + PAPER_CIRCLE
            + '[[initial]]\nname = "near"\npose = [1.0, 0.1, 0.0]\n')


def one_run_study(name: str, description: str) -> str:
    """A study file of one short kinematic run: sigma (position priority) on the paper's
    circle from the paper's start."""
    return study_preamble(name, description) + laws("sigma") + PAPER_CIRCLE


WriteStudy = Callable[..., Path]
"""``write(text, name="study.toml") -> Path``: the ``study_file`` fixture of ``conftest.py``."""


def write_study(folder: Path, text: str, name: str = "study.toml") -> Path:
    """``folder/name``: the study file ``text``."""
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def finished_results(folder: Path, study_text: str) -> Path:
    """``folder/results``: the study ``study_text`` (saved as ``folder/study.toml``) run into
    it, serially, without progress output."""
    from qpguide.studies.runner import run_study
    from qpguide.studies.schema import load_study

    run_study(load_study(write_study(folder, study_text)), folder / "results", progress=False)
    return folder / "results"


def volksbot() -> Robot:
    return qpguide.load_robot(MODELS / "volksbot.toml")


def youbot() -> Robot:
    return qpguide.load_robot(MODELS / "youbot.toml")


def paper_reference() -> PathHeadingReference:
    """Circle of radius 1 m at 0.2 m/s, constant heading 0: eqs. (36)-(37) hold."""
    return qpguide.references.circle(radius=1.0, speed=0.2, heading=0.0)


finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def robots(draw: st.DrawFn, min_wheels: int = 3, max_wheels: int = 8) -> Robot:
    """Random regular robots: any layout, roller angles within 60 deg of an omni wheel."""
    n = draw(st.integers(min_wheels, max_wheels))
    wheels = []
    for _ in range(n):
        d = draw(st.floats(0.05, 0.5))
        a = draw(st.floats(-math.pi, math.pi))
        wheels.append(Wheel(
            position=(d * math.cos(a), d * math.sin(a)),
            hub_axis_deg=draw(st.floats(-180.0, 180.0)),
            gamma_deg=draw(st.floats(-60.0, 60.0)),
            radius=draw(st.floats(0.02, 0.12)),
            qdot_max=draw(st.floats(2.0, 30.0)),
        ))
    robot = Robot.from_wheels("random", wheels, analysis_only=True)
    assume(not robot.singular and robot.analysis.condition_number < 1e3)
    return Robot.from_wheels("random", wheels)


@st.composite
def poses(draw: st.DrawFn, span: float = 3.0) -> tuple[float, float, float]:
    return (draw(st.floats(-span, span)), draw(st.floats(-span, span)),
            draw(st.floats(-2 * math.pi, 2 * math.pi)))


@st.composite
def references(draw: st.DrawFn) -> PathHeadingReference:
    """Random circles, lines and lemniscates with constant heading or heading rate."""
    kind = draw(st.sampled_from(["circle", "line", "lemniscate", "pose"]))
    heading = draw(st.floats(-math.pi, math.pi))
    rate = draw(st.sampled_from([0.0, draw(st.floats(-1.5, 1.5))]))
    if kind == "circle":
        return qpguide.references.circle(draw(st.floats(0.2, 3.0)), draw(st.floats(-1.0, 1.0)),
                                         heading=heading, heading_rate=rate)
    if kind == "line":
        return qpguide.references.straight_line(
            (0.0, 0.0), (draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0))),
            heading=heading, heading_rate=rate)
    if kind == "lemniscate":
        return qpguide.references.lemniscate(draw(st.floats(0.2, 2.0)), draw(st.floats(0.05, 1.0)),
                                             heading=heading, heading_rate=rate)
    return qpguide.references.constant_pose((draw(st.floats(-2, 2)), draw(st.floats(-2, 2))),
                                            heading)
