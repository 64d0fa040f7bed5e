"""Factories of standard robots, references and hypothesis strategies (shared by tests)."""

from __future__ import annotations

import math
from pathlib import Path

from hypothesis import assume
from hypothesis import strategies as st

import qpguide
from qpguide.references import PathHeadingReference
from qpguide.robot.model import Robot, Wheel

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
INVALID = MODELS / "invalid"
STUDIES = ROOT / "studies"

PAPER_POSE0 = (-1.0, -1.0, math.pi / 2)
"""The paper study's initial pose: saturates the Volksbot for several seconds."""


def study_preamble(name: str, description: str = "", duration: float = 1.0, dt: float = 0.02,
                   priorities: tuple[str, ...] = ("position",)) -> str:
    """The top of a test study file on the Volksbot: name, robot, duration, step, priorities."""
    prios = ", ".join(f'"{p}"' for p in priorities)
    return f"""
name = "{name}"
description = "{description}"
robots = ["{(MODELS / 'volksbot.toml').as_posix()}"]
duration = {duration}
dt = {dt}
priorities = [{prios}]
"""


CIRCLE_FROM_PAPER_START = """[[reference]]
name = "circle"
type = "circle"
radius = 1.0
speed = 0.2
[[initial]]
name = "paper"
pose = [-1.0, -1.0, 90.0]
"""
"""The paper's circle and start, as study-file tables."""


def four_run_study(name: str, description: str) -> str:
    """A study file of four short kinematic runs: clip and sigma (position priority) on the
    paper's circle, from the paper's start and from a start near the path."""
    return (study_preamble(name, description) + '[[controller]]\nname = "clip"\n'
            '[[controller]]\nname = "sigma"\n' + CIRCLE_FROM_PAPER_START
            + '[[initial]]\nname = "near"\npose = [1.0, 0.1, 0.0]\n')


def one_run_study(name: str, description: str) -> str:
    """A study file of one short kinematic run: sigma (position priority) on the paper's
    circle from the paper's start."""
    return (study_preamble(name, description) + '[[controller]]\nname = "sigma"\n'
            + CIRCLE_FROM_PAPER_START)


def finished_results(folder: Path, study_text: str) -> Path:
    """``folder/results``: the study ``study_text`` (saved as ``folder/study.toml``) run into
    it, serially, without progress output."""
    from qpguide.studies.runner import run_study
    from qpguide.studies.schema import load_study

    study = folder / "study.toml"
    study.write_text(study_text, encoding="utf-8")
    run_study(load_study(study), folder / "results", progress=False)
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
