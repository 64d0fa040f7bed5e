"""Simulation speed of the dynamic plant: wall seconds per simulated second.

The paper scenario with each low-level loop at 1 kHz and each motor model, against the
target of :data:`TARGET` times real time.
"""

from __future__ import annotations

from typing import Any

from qpguide.bench.timing import MODELS, PAPER_POSE0, median_wall
from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.dynamics import dynamic_model, plant_substeps
from qpguide.robot.loader import load_robot
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

TARGET = 20.0
"""Required speed-up over real time."""


def run(quick: bool) -> str:
    duration = 5.0 if quick else 30.0
    reps = 3 if quick else 5
    robot = load_robot(MODELS / "volksbot.toml")
    ref = circle(radius=1.0, speed=0.2, heading=0.0)
    rows = []
    for lowlevel in ("pid", "computed_torque"):
        for motor, compiled in (("quasi_static", False), ("inductive", False),
                                ("inductive", True)):
            c = make_controller("sigma", robot, priority="position")
            kw: dict[str, Any] = {"plant": "dynamic", "lowlevel": lowlevel, "motor": motor,
                                  "compiled": compiled}
            simulate(robot, c, ref, PAPER_POSE0, 0.1, 0.01, **kw)  # design, code generation
            per = median_wall(lambda c=c, kw=kw: simulate(  # type: ignore[misc]
                robot, c, ref, PAPER_POSE0, duration, 0.01, **kw), reps) / duration
            n_sub = plant_substeps(dynamic_model(robot, motor_model=motor), 1e-3)
            what = f"{lowlevel}, {motor}{', compiled' if compiled else ''}"
            rows.append([f"{what} ({n_sub} RK4 substeps/ms)", f"{per:.4f}",
                         f"{1 / per:.1f}x", "yes" if 1 / per >= TARGET else "NO"])
    c = make_controller("sigma", robot, priority="position")
    per = median_wall(lambda: simulate(robot, c, ref, PAPER_POSE0, duration, 0.01),
                      reps) / duration
    rows.append(["kinematic plant (reference)", f"{per:.4f}", f"{1 / per:.1f}x", "-"])
    return format_table(
        [f"volksbot, sigma, guidance 100 Hz, low level 1 kHz, {duration:g} s",
         "wall s / sim s", "real time", f">= {TARGET:g}x"], rows)
