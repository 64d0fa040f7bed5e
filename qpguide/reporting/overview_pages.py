"""The overview pages: one page per robot (geometry, Lemma 1, the feasible twists)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from matplotlib.figure import Figure

from qpguide.reporting.layout import footer, page
from qpguide.reporting.results import Results
from qpguide.reporting.robot_figure import draw_polytope, draw_robot, draw_top_speed
from qpguide.reporting.style import PAGE
from qpguide.reporting.tables import group_rows
from qpguide.robot.describe import describe_robot

__all__ = ["robot_page", "robot_groups", "differing_parameters"]


def _page_text(res: Results, name: str) -> str:
    """What the robot page of ``name`` shows, but its name and file."""
    return "\n".join(describe_robot(res.robot(name)).splitlines()[1:])


def robot_groups(res: Results) -> list[tuple[str, ...]]:
    """The robots of the study in run order, grouped by the robot page they would draw:
    robots whose geometry, wheel limits and Lemma 1 analysis read the same (say, one
    model file with a different friction coefficient each) share one page."""
    groups = group_rows(res.robots(), lambda name: _page_text(res, name))
    return [tuple(g) for g in groups.values()]


def _lookup(table: dict[str, Any], dotted: str) -> Any:
    value: Any = table
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def differing_parameters(res: Results, names: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``(dotted key, value of each robot of names)`` for the model parameters in which the
    robots differ: their overrides of the study, against the value in their model copy
    (``None``: neither sets it)."""
    overrides = {n: res.robot_overrides(n) for n in names}
    files = {n: res.folder.model_file(n) for n in names}
    keys = sorted({k for o in overrides.values() for k in o} - {"contact.mjcf"})
    out = []
    for k in keys:
        values = [overrides[n].get(k, _lookup(files[n], k)) for n in names]
        if len({json.dumps(v, sort_keys=True) for v in values}) > 1:
            out.append((k, values))
    return out


def _value(v: Any) -> str:
    return "the model's default" if v is None else json.dumps(v)


def robot_page(res: Results, name: str, same: Sequence[str] = ()) -> Figure:
    """The robot page of ``name``, and of the robots ``same`` whose page reads the same
    (:func:`robot_groups`): their differing parameters are listed under the title."""
    robot = res.robot(name)
    names = [name, *same]
    if same:
        title = "Robots " + ", ".join(f"'{n}'" for n in names)
        differ = differing_parameters(res, names)
        subtitle = ("the same geometry, wheels and Lemma 1 analysis; " + (
            "they differ in " + "; ".join(
                f"{k} = " + ", ".join(f"{_value(v)} ({n})" for n, v in
                                      zip(names, vals, strict=True))
                for k, vals in differ) if differ else
            "their model copies differ only in what this page does not show (Appendix B)"))
        fig = page(f"{title}: geometry, Lemma 1 and the feasible twists", subtitle)
    else:
        fig = page(f"Robot '{name}': geometry, Lemma 1 and the feasible twists")
    ax1 = fig.add_axes((0.06, 0.40, 0.28, 0.52))
    draw_robot(ax1, robot)
    speeds = []
    for ref in res.study.get("reference", []):
        speed = _reference_speed(ref)
        if speed is not None:
            speeds.append((str(ref.get("name")), speed))
    ax2 = fig.add_axes((0.39, 0.40, 0.27, 0.52))
    draw_polytope(ax2, robot, speeds)
    ax3 = fig.add_axes((0.73, 0.44, 0.22, 0.42), projection="polar")
    draw_top_speed(ax3, robot)
    lines = describe_robot(robot).splitlines()
    split = next((i for i, line in enumerate(lines) if line.startswith("Lemma 1")),
                 (len(lines) + 1) // 2)
    right = lines[split:]
    if robot.dynamics is not None:
        right += ["", "(dynamics, PID design, traction and contact: Appendix B, or qpguide",
                  f" {res.check_model_command(name)})"]
    # The text fills the band below the figures (0.31 of the page) at most at 6.5 pt.
    n_lines = max(len(lines[:split]), len(right[:30]))
    size = min(6.5, 0.29 * PAGE[1] * 72.0 / (1.18 * max(n_lines, 1)))
    for x, chunk in ((0.03, lines[:split]), (0.60, right)):
        fig.text(x, 0.33, "\n".join(_clip(line, 120) for line in chunk[:30]),
                 fontsize=size, family="monospace", va="top")
    footer(fig, res, "robot " + ", ".join(names))
    return fig


def _clip(line: str, n: int) -> str:
    return line if len(line) <= n else line[: n - 3] + "..."


def _reference_speed(ref: dict[str, Any]) -> float | None:
    """Largest ``|rdot_d|`` of a reference table of the study file [m/s]."""
    kind = ref.get("type")
    if kind == "circle":
        return abs(float(ref.get("speed", 0.2)))
    if kind == "straight_line":
        vx, vy = ref.get("velocity", (0.1, 0.0))
        return math.hypot(float(vx), float(vy))
    if kind == "lemniscate":
        # |rdot| = a w sqrt(cos^2(wt) + cos^2(2wt)), largest (sqrt 2) at t = 0.
        return math.sqrt(2.0) * float(ref.get("size", 1.0)) * abs(float(
            ref.get("frequency", 0.2)))
    return None
