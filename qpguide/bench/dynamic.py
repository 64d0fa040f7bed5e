"""Simulation speed of the dynamic plant: wall seconds per simulated second.

The paper scenario (Volksbot, circle, sigma law, position priority) with each
low-level loop at 1 kHz and each motor model (quasi-static is the default
for the Volksbot; the inductive model with 11 RK4 substeps per period, run
by CasADi's virtual machine or compiled to C); the target is at least 20x
faster than real time (wall/sim <= 0.05) with the 1 kHz low level.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.dynamics import dynamic_model, plant_substeps
from qpguide.robot.loader import load_robot
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

MODELS = Path(__file__).resolve().parents[2] / "models"
TARGET = 20.0
"""Required speed-up over real time."""


def run(quick: bool) -> str:
    duration = 5.0 if quick else 30.0
    reps = 3 if quick else 5
    robot = load_robot(MODELS / "volksbot.toml")
    ref = circle(radius=1.0, speed=0.2, heading=0.0)
    pose0 = (-1.0, -1.0, math.pi / 2)
    rows = []
    for lowlevel in ("pid", "computed_torque"):
        for motor, compiled in (("quasi_static", False), ("inductive", False),
                                ("inductive", True)):
            c = make_controller("sigma", robot, priority="position")
            kw: dict[str, Any] = {"motor": motor, "compiled": compiled}
            simulate(robot, c, ref, pose0, 0.1, 0.01, plant="dynamic", lowlevel=lowlevel,
                     **kw)  # design, code generation
            walls = []
            for _ in range(reps):
                t0 = time.perf_counter()
                simulate(robot, c, ref, pose0, duration, 0.01, plant="dynamic",
                         lowlevel=lowlevel, **kw)
                walls.append(time.perf_counter() - t0)
            walls.sort()
            per = walls[len(walls) // 2] / duration
            n_sub = plant_substeps(dynamic_model(robot, motor_model=motor), 1e-3)
            what = f"{lowlevel}, {motor}{', compiled' if compiled else ''}"
            rows.append([f"{what} ({n_sub} RK4 substeps/ms)", f"{per:.4f}",
                         f"{1 / per:.1f}x", "yes" if 1 / per >= TARGET else "NO"])
    c = make_controller("sigma", robot, priority="position")
    walls = []
    for _ in range(reps):
        t0 = time.perf_counter()
        simulate(robot, c, ref, pose0, duration, 0.01)
        walls.append(time.perf_counter() - t0)
    walls.sort()
    per = walls[len(walls) // 2] / duration
    rows.append(["kinematic plant (reference)", f"{per:.4f}", f"{1 / per:.1f}x", "-"])
    return format_table(
        [f"volksbot, sigma, guidance 100 Hz, low level 1 kHz, {duration:g} s",
         "wall s / sim s", "real time", f">= {TARGET:g}x"], rows)
