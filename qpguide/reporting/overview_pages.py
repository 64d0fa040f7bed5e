"""The overview pages: one page per robot (geometry, Lemma 1, the feasible twists)."""

from __future__ import annotations

import json
import math
from typing import Any

from matplotlib.figure import Figure

from qpguide.reporting.layout import footer, page
from qpguide.reporting.results import Results
from qpguide.reporting.robot_figure import draw_polytope, draw_robot, draw_top_speed
from qpguide.reporting.style import PAGE
from qpguide.robot.describe import describe_robot

__all__ = ["robot_page"]


# ---------------------------------------------------------------- robot page

def robot_page(res: Results, name: str) -> Figure:
    robot = res.robot(name)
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
        settings = "".join(f" --set {k}={json.dumps(v)}"
                           for k, v in res.robot_overrides(name).items())
        right += ["", "(dynamics, PID design, traction and contact: Appendix B, or qpguide",
                  f" check-model <results folder>/models/{name}.toml{settings})"]
    # The text fills the band below the figures (0.31 of the page) at most at 6.5 pt.
    n_lines = max(len(lines[:split]), len(right[:30]))
    size = min(6.5, 0.29 * PAGE[1] * 72.0 / (1.18 * max(n_lines, 1)))
    for x, chunk in ((0.03, lines[:split]), (0.60, right)):
        fig.text(x, 0.33, "\n".join(_clip(line, 120) for line in chunk[:30]),
                 fontsize=size, family="monospace", va="top")
    footer(fig, res, f"robot {name}")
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
