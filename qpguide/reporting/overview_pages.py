"""The overview pages: the title page and one page per robot."""

from __future__ import annotations

import json
import math
import textwrap
from collections.abc import Sequence
from typing import Any

from matplotlib.figure import Figure

from qpguide.reporting import tables as tb
from qpguide.reporting.layout import footer, page, tolerances
from qpguide.reporting.results import Results
from qpguide.reporting.robot_figure import draw_polytope, draw_robot, draw_top_speed
from qpguide.reporting.style import PAGE, variant_name
from qpguide.robot.describe import describe_robot

__all__ = ["title_page", "robot_page"]


def _kv_block(fig: Figure, x: float, y: float, title: str, items: Sequence[tuple[str, str]],
              width: int = 70) -> float:
    fig.text(x, y, title, fontsize=10, fontweight="bold", va="top")
    y -= 0.032
    for k, v in items:
        lines = textwrap.wrap(v, width) or [""]
        fig.text(x, y, k, fontsize=8, va="top", color="#333333")
        for line in lines:
            fig.text(x + 0.13, y, line, fontsize=8, va="top", family="monospace")
            y -= 0.024
    return y - 0.015


def title_page(res: Results) -> Figure:
    s = res.study
    env = res.environment
    rows = res.rows
    fig = Figure(figsize=PAGE)
    fig.text(0.05, 0.93, f"Study '{res.name}'", fontsize=20, fontweight="bold", va="top")
    desc = textwrap.wrap(str(s.get("description", "")), 130)
    fig.text(0.05, 0.87, "\n".join(desc), fontsize=9, va="top", style="italic")
    y_top = 0.87 - 0.024 * len(desc) - 0.03
    variants = list(dict.fromkeys(variant_name(*tb.variant(r)) for r in rows))
    plants = list(dict.fromkeys(r["plant"] for r in rows))
    named = list(dict.fromkeys(r["initial"] for r in rows if r["initial_kind"] == "named"))
    n_random = len({r["initial"] for r in rows if r["initial_kind"] == "random"})
    inits = ", ".join([*named, *([f"{n_random} random"] if n_random else [])])
    gains = s.get("gains", {})
    ptol, htol = tolerances(res)
    n_ok = sum(r["status"] == "ok" for r in rows)
    compared = [
        ("laws", ", ".join(variants)),
        ("robots", ", ".join(res.robots())),
        ("references", ", ".join(dict.fromkeys(r["reference"] for r in rows))),
        ("initial conds.", inits),
        ("plants", ", ".join(plants)),
        ("time", f"duration {s.get('duration')} s, guidance period dt = "
                 f"{s.get('dt', 0.01)} s"),
        ("gains", f"Kr = {gains.get('kr', 2.0)} 1/s, Kphi = {gains.get('kphi', 2.0)} 1/s"),
        ("tolerances", f"position {ptol:g} m, heading {htol:g} rad (settling times)"),
        ("runs", f"{len(rows)} ({n_ok} succeeded, {len(rows) - n_ok} failed)"),
    ]
    y = _kv_block(fig, 0.05, y_top, "What was compared", compared, 120)
    vers = env.get("versions", {})
    mach = env.get("machine", {})
    timing = res.timing
    provenance = [
        ("versions", ", ".join(f"{k} {v}" for k, v in vers.items())),
        ("git revision", str(env.get("git_revision", "unknown"))),
        ("results date", str(env.get("date", ""))),
        ("machine", f"{mach.get('cpu', '?')}, {mach.get('cores', '?')} cores, "
                    f"{mach.get('system', '')}"),
        ("seed", str(env.get("seed"))),
    ]
    if timing:
        provenance.append(("last run", f"{timing.get('executed')} runs executed, "
                           f"{timing.get('skipped')} reused, {timing.get('executor')} "
                           f"executor, {timing.get('jobs')} jobs, "
                           f"{timing.get('wall_time', math.nan):.1f} s wall"))
    _kv_block(fig, 0.05, y, "Provenance", provenance, 120)
    fig.text(0.05, 0.03, "Method: G. Indiveri, 'Swedish Wheeled Omnidirectional Mobile Robots: "
             "Kinematics Analysis and Control', IEEE T-RO 25(1), 2009. Equation numbers refer "
             "to that paper.", fontsize=7, color="#555555")
    return fig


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
        right += ["", "(dynamics, PID design, traction and contact: qpguide check-model",
                  f" <results folder>/models/{name}.toml{settings})"]
    for x, chunk in ((0.03, lines[:split]), (0.60, right)):
        fig.text(x, 0.33, "\n".join(_clip(line, 120) for line in chunk[:30]),
                 fontsize=6.5, family="monospace", va="top")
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
