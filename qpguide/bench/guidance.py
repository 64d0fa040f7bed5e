"""Time per ``command`` call of the closed-form laws, and the paper scenario's wall time."""

from __future__ import annotations

import math
import time
from pathlib import Path

from qpguide.bench.timing import time_calls
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.loader import load_robot
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

MODELS = Path(__file__).resolve().parents[2] / "models"
CONTROLLERS = ("unsaturated", "clip", "scale", "sigma")


def _pose(i: int) -> tuple[float, float, float]:
    # A deterministic sweep of poses, saturating and not, so no branch is favoured.
    a = 0.7 * i
    return (1.5 * math.cos(a), 1.5 * math.sin(1.3 * a), 2.0 * math.sin(0.37 * a))


def run(quick: bool) -> str:
    n = 2000 if quick else 20000
    ref = circle(1.0, 0.2)
    poses = [_pose(i) for i in range(n)]
    rows = []
    for model in ("volksbot", "youbot"):
        robot = load_robot(MODELS / f"{model}.toml")
        for name in CONTROLLERS:
            c = make_controller(name, robot, priority="position")
            def call(i: int, c: GuidanceLaw = c) -> object:
                return c.command(0.01 * i, poses[i], ref)

            tm = time_calls(call, n)
            rows.append([f"{name} ({model}, N={robot.n_wheels})",
                         f"{tm.median * 1e6:.2f}", f"{tm.p99 * 1e6:.2f}"])
    table = format_table(["command", "median [us]", "p99 [us]"], rows)
    robot = load_robot(MODELS / "volksbot.toml")
    srows = []
    reps = 3 if quick else 15
    for name in CONTROLLERS:
        c = make_controller(name, robot, priority="position")
        walls = []
        for _ in range(reps):
            t0 = time.perf_counter()
            simulate(robot, c, ref, (-1.0, -1.0, math.pi / 2), 30.0, 0.01)
            walls.append(time.perf_counter() - t0)
        walls.sort()
        srows.append([name, f"{walls[len(walls) // 2]:.3f}"])
    sim = format_table(["30 s paper scenario at 100 Hz (volksbot)", "median wall [s]"], srows)
    return f"{table}\n\n{sim}"
