"""Simulation speed of the contact-physics plant (MuJoCo), and its loop against MuJoCo alone.

The paper scenario with 100 Hz guidance, each low-level loop at 1 kHz and 1 ms physics,
against :data:`TARGET`; and, in CPU time, the plant replaying one run's commands against
a plain ``mj_step`` loop of the same model with the same wheel torques (``plant /
mj_step``, 1: the plant costs nothing beyond MuJoCo), against :data:`LOOP_TARGET`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpguide.bench.timing import MODELS, PAPER_POSE0
from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.loader import load_robot
from qpguide.sim.plants.mujoco_ import MujocoPlant
from qpguide.sim.plants.mujoco_model import build_model, mujoco_warnings
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

TARGET = 15.0
"""Required speed-up over real time (Volksbot, 12 rollers, 1 ms physics)."""

LOOP_TARGET = 0.8
"""Required speed of the plant's loop as a fraction of a plain ``mj_step`` loop."""


def _plant_alone(plant: MujocoPlant, commands: NDArray[np.float64], dt: float) -> float:
    """CPU seconds of the plant replaying ``commands`` (one row per guidance step)."""
    K = commands.shape[0]
    t0 = time.process_time()
    run = plant.start(PAPER_POSE0, dt, K)
    for k in range(K):
        run.measured_pose()
        run.advance(k, commands[k])
    run.finish()
    return time.process_time() - t0


def _mj_step_alone(plant: MujocoPlant, torques: NDArray[np.float64], steps: int,
                   dt: float) -> float:
    """CPU seconds of plain ``mj_step`` on the plant's model: ``torques`` (one row per
    guidance step) held over ``steps`` physics steps each, from the plant's start."""
    import mujoco

    run: Any = plant.start(PAPER_POSE0, dt, 1)  # the same model and initial state
    m, d = run.m, run.d
    dofs = plant.model.wheel_dofs
    step = mujoco.mj_step
    qfrc = d.qfrc_applied
    t0 = time.process_time()
    with mujoco_warnings():
        for tau in torques:
            qfrc[dofs] = tau
            for _ in range(steps):
                step(m, d)
    return time.process_time() - t0


def run(quick: bool) -> str:
    duration = 3.0 if quick else 10.0
    reps = 3 if quick else 5
    dt = 0.01
    ref = circle(radius=1.0, speed=0.2, heading=0.0)
    rows = []
    for name, rollers in (("volksbot", 12), ("volksbot", 24), ("youbot", 12)):
        robot = load_robot(MODELS / f"{name}.toml", overrides={"contact.rollers": rollers})
        build_model(robot)  # built once: the plants of this robot get it from the cache
        for lowlevel in ("pid", "computed_torque"):
            plant = MujocoPlant(robot, lowlevel)
            c = make_controller("sigma", robot, priority="position")
            simulate(robot, c, ref, PAPER_POSE0, 0.1, dt, plant=plant)  # PID design, compiles
            cpu = []
            for _ in range(reps):
                t0 = time.process_time()
                res = simulate(robot, c, ref, PAPER_POSE0, duration, dt, plant=plant)
                cpu.append(time.process_time() - t0)
            per = float(np.median(cpu)) / duration
            steps = plant.timing(dt).ticks * plant.substeps(plant.timing(dt).period)
            commands = np.asarray(res.qdot_cmd)
            torques = np.asarray(res.signals["torque"])
            ours, plain = [], []
            for _ in range(reps):  # interleaved: the machine's load hits both alike
                ours.append(_plant_alone(plant, commands, dt))
                plain.append(_mj_step_alone(plant, torques, steps, dt))
            ratio = float(np.median(plain)) / float(np.median(ours))
            target = TARGET if (name, rollers) == ("volksbot", 12) else None
            rows.append([f"{name}, {rollers} rollers, {lowlevel}", f"{per:.4f}", f"{1 / per:.1f}x",
                         "-" if target is None else ("yes" if 1 / per >= target else "NO"),
                         f"{float(np.median(ours)) / duration:.4f}",
                         f"{float(np.median(plain)) / duration:.4f}", f"{ratio:.2f}",
                         "yes" if ratio >= LOOP_TARGET else "NO"])
    return format_table(
        [f"mujoco plant, sigma, guidance 100 Hz, low level 1 kHz, physics 1 ms, {duration:g} s",
         "CPU s / sim s", "real time", f">= {TARGET:g}x", "plant CPU s / sim s",
         "mj_step CPU s / sim s", "plant / mj_step", f">= {LOOP_TARGET:g}"], rows)
