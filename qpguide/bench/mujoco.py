"""Simulation speed of the contact-physics plant (MuJoCo): wall seconds per simulated second.

The paper scenario (circle, sigma law, position priority) with 100 Hz guidance
and each low-level loop at 1 kHz, physics at 1 ms, on the Volksbot (3 wheels)
and the youBot (4 mecanum wheels), 12 rollers per wheel and 24 for the
Volksbot; the target is at least 15x faster than real time for the Volksbot
at 12 rollers. Beside it, the real-time factor of MuJoCo's ``mj_step`` alone
(the robot at rest on the floor, nothing else computed): the ceiling the
Python loop around it (low-level law, motors, contact impulses) is measured
against.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.loader import load_robot
from qpguide.sim.plants.mujoco_ import MujocoPlant
from qpguide.sim.plants.mujoco_model import MujocoModel, build_model, mujoco_warnings
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

MODELS = Path(__file__).resolve().parents[2] / "models"
TARGET = 15.0
"""Required speed-up over real time (Volksbot, 12 rollers, 1 ms physics)."""


def _physics_alone(mm: MujocoModel, reps: int) -> float:
    """Real-time factor of ``mj_step`` alone: the robot at rest on the floor."""
    import mujoco

    m = mm.model
    d = mujoco.MjData(m)
    d.qpos[:] = mm.settled
    steps = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(500):
            mujoco.mj_step(m, d)
        steps.append((time.perf_counter() - t0) / 500)
    return float(m.opt.timestep) / float(np.median(steps))


def run(quick: bool) -> str:
    duration = 3.0 if quick else 10.0
    reps = 3 if quick else 5
    ref = circle(radius=1.0, speed=0.2, heading=0.0)
    pose0 = (-1.0, -1.0, math.pi / 2)
    rows = []
    for name, rollers in (("volksbot", 12), ("volksbot", 24), ("youbot", 12)):
        robot = load_robot(MODELS / f"{name}.toml", overrides={"contact.rollers": rollers})
        mm = build_model(robot)  # built once: the plants of this robot get it from the cache
        with mujoco_warnings():  # not into MUJOCO_LOG.TXT in the working directory
            physics = _physics_alone(mm, reps)
        for lowlevel in ("pid", "computed_torque"):
            plant = MujocoPlant(robot, lowlevel)
            c = make_controller("sigma", robot, priority="position")
            simulate(robot, c, ref, pose0, 0.1, 0.01, plant=plant)  # PID design, caches
            walls = []
            for _ in range(reps):
                t0 = time.perf_counter()
                simulate(robot, c, ref, pose0, duration, 0.01, plant=plant)
                walls.append(time.perf_counter() - t0)
            per = np.median(walls) / duration
            target = TARGET if (name, rollers) == ("volksbot", 12) else None
            rows.append([f"{name}, {rollers} rollers, {lowlevel}", f"{per:.4f}", f"{1 / per:.1f}x",
                         f"{physics:.1f}x",
                         "-" if target is None else ("yes" if 1 / per >= target else "NO")])
    return format_table(
        [f"mujoco plant, sigma, guidance 100 Hz, low level 1 kHz, physics 1 ms, {duration:g} s",
         "wall s / sim s", "real time", "mj_step alone", f">= {TARGET:g}x"], rows)
