"""Time per ``command`` call of the guidance laws, and what the simulator adds to it.

Four tables: the closed-form laws per call on a sweep of poses; ``sigma`` against
``exact`` and a plain transcription of eqs. (31)-(34) on saturated and unsaturated
steps, in alternating blocks (all three see the same machine load); the 30 s paper
scenario (Sec. IV, Fig. 4) with the simulator's overhead per step beyond ``command``;
every law on regular N-gons of omni wheels.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from qpguide.bench.sigma_plain import PlainSigma
from qpguide.bench.timing import MODELS, PAPER_POSE0, time_calls
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.registry import make_controller
from qpguide.references import Reference, circle
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot, Wheel
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

CONTROLLERS = ("unsaturated", "clip", "scale", "sigma", "exact")
WHEEL_COUNTS = (3, 4, 6, 8, 12, 16)
LAWS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    *((name, name, {}) for name in (*CONTROLLERS, "lexqp")),
    ("lexqp decoupled", "lexqp", {"decoupled": True}),
    ("mpc", "mpc", {}),
)
"""Rows of the wheel-count table: label, registry name, options."""


def _pose(i: int) -> tuple[float, float, float]:
    # A deterministic sweep of poses, saturating and not, so no branch is favoured.
    a = 0.7 * i
    return (1.5 * math.cos(a), 1.5 * math.sin(1.3 * a), 2.0 * math.sin(0.37 * a))


def polygon_robot(n: int, radius: float = 0.2, wheel_radius: float = 0.05,
                  qdot_max: float = 10.0) -> Robot:
    """``n >= 3`` omni wheels evenly spaced on a circle of ``radius`` [m], hub axes radial
    (as ``models/omni4.toml``), of ``wheel_radius`` [m] and limit ``qdot_max`` [rad/s]."""
    wheels = []
    for i in range(n):
        a = 360.0 * i / n
        wheels.append(Wheel(position=(radius * math.cos(math.radians(a)),
                                      radius * math.sin(math.radians(a))),
                            hub_axis_deg=a, gamma_deg=0.0, radius=wheel_radius,
                            qdot_max=qdot_max))
    return Robot.from_wheels(f"omni{n}", wheels,
                             description=f"{n} omni wheels on a {radius} m circle (bench)")


def _split_poses(robot: Robot, ref: Reference, count: int
                 ) -> tuple[list[tuple[float, tuple[float, float, float]]], ...]:
    """``(t, pose)`` where ``sigma`` and ``exact`` both saturate, and where neither does."""
    sig = make_controller("sigma", robot)
    ex = make_controller("exact", robot)
    sat: list[tuple[float, tuple[float, float, float]]] = []
    free: list[tuple[float, tuple[float, float, float]]] = []
    i = 0
    while (len(sat) < count or len(free) < count) and i < 200 * count:
        t = 0.0137 * i
        s = ref(t)
        # Near the reference (unsaturated) and far from it (saturated), alternately.
        d = 0.02 if i % 2 else 1.5
        a, b, c = _pose(i)
        pose = (s.r[0] + d * a, s.r[1] + d * b, s.phi + d * c)
        sig.command(t, pose, ref)
        ex.command(t, pose, ref)
        if sig.saturated and ex.saturated and len(sat) < count:
            sat.append((t, pose))
        elif not sig.saturated and not ex.saturated and len(free) < count:
            free.append((t, pose))
        i += 1
    return sat, free


def _block_time(command: Callable[[float, Any, Reference], Any], ref: Reference,
                points: Sequence[tuple[float, tuple[float, float, float]]]) -> float:
    """Mean CPU time per call [s] over one pass of ``points``."""
    clock = time.process_time
    t0 = clock()
    for t, pose in points:
        command(t, pose, ref)
    return (clock() - t0) / len(points)


def _exact_vs_sigma(quick: bool) -> str:
    ref = circle(1.0, 0.2)
    count = 200 if quick else 500
    reps = 25 if quick else 61
    rows = []
    for model in ("volksbot", "youbot", "omni6"):
        robot = load_robot(MODELS / f"{model}.toml")
        commands = (make_controller("sigma", robot).command,
                    make_controller("exact", robot).command, PlainSigma(robot).command)
        for label, points in zip(("saturated", "unsaturated"),
                                 _split_poses(robot, ref, count), strict=True):
            if not points:
                continue
            times: list[list[float]] = [[], [], []]
            for command in commands:
                _block_time(command, ref, points)
            for r in range(reps):  # alternating blocks: all see the same machine load
                for j in range(3):
                    i = (r + j) % 3  # who goes first rotates
                    times[i].append(_block_time(commands[i], ref, points))
            ts, te, tp = (np.array(v) for v in times)
            rows.append([f"{model} (N={robot.n_wheels})", label, str(len(points)),
                         f"{np.median(ts) * 1e6:.2f}", f"{np.median(te) * 1e6:.2f}",
                         f"{np.median(tp) * 1e6:.2f}", f"{np.median(te / ts):.3f}",
                         f"{np.median(ts / tp):.3f}"])
    return format_table(["robot", "steps", "poses", "sigma [us]", "exact [us]",
                         "plain eqs. (31)-(34) [us]", "exact / sigma", "sigma / plain"], rows)


def _paper_scenario(quick: bool) -> str:
    robot = load_robot(MODELS / "volksbot.toml")
    ref = circle(1.0, 0.2)
    reps = 9 if quick else 21
    steps = 3000
    walls: dict[str, list[float]] = {name: [] for name in CONTROLLERS}
    over: dict[str, list[float]] = {name: [] for name in CONTROLLERS}
    cmd: dict[str, list[float]] = {name: [] for name in CONTROLLERS}
    laws = {name: make_controller(name, robot, priority="position") for name in CONTROLLERS}
    for _ in range(reps):  # the laws interleaved, run after run
        for name, law in laws.items():
            t0 = time.perf_counter()
            res = simulate(robot, law, ref, PAPER_POSE0, 30.0, 0.01)
            wall = time.perf_counter() - t0
            walls[name].append(wall)
            over[name].append((wall - float(np.sum(res.solve_time))) / steps)
            cmd[name].append(float(np.sum(res.solve_time)) / steps)
    rows = [[name, f"{statistics.median(walls[name]):.4f}",
             f"{statistics.median(cmd[name]) * 1e6:.2f}",
             f"{statistics.median(over[name]) * 1e6:.2f}"] for name in CONTROLLERS]
    # The command times say how fast the machine ran in this minute: its speed drifts, and
    # the overhead with it.
    return format_table(["30 s paper scenario at 100 Hz (volksbot)", "median wall [s]",
                         "command() [us/step]", "overhead beyond command() [us/step]"], rows)


def _law_cost(robot: Robot, name: str, options: dict[str, Any], duration: float,
              reps: int) -> float:
    """Median command time [s] in closed loop on the paper scenario (median over runs)."""
    law = make_controller(name, robot, priority="position", **options)
    ref = circle(1.0, 0.2)
    meds = []
    for _ in range(reps):
        res = simulate(robot, law, ref, PAPER_POSE0, duration, 0.01)
        meds.append(float(np.median(res.solve_time)))
    return statistics.median(meds)


def _wheel_counts(quick: bool) -> str:
    robots = {n: polygon_robot(n) for n in WHEEL_COUNTS}
    rows = []
    for label, name, options in LAWS:
        row = [label]
        mpc = name == "mpc"
        for n in WHEEL_COUNTS:
            if mpc and quick and n > 8:
                row.append("-")
                continue
            duration, reps = ((0.3 if quick else 1.0, 1) if mpc else
                              (5.0 if quick else 10.0, 1 if quick else 3))
            cost = _law_cost(robots[n], name, options, duration, reps)
            row.append(f"{cost * 1e6:.0f}" if mpc else f"{cost * 1e6:.2f}")
        rows.append(row)
    return format_table(["median command [us], paper scenario"]
                        + [f"N={n}" for n in WHEEL_COUNTS], rows)


def _per_call(quick: bool) -> str:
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
    return format_table(["command", "median [us]", "p99 [us]"], rows)


SECTIONS: tuple[tuple[str, Callable[[bool], str]], ...] = (
    ("per call, pose sweep", _per_call),
    ("sigma against exact and a plain transcription of eqs. (31)-(34), CPU time, "
     "alternating blocks", _exact_vs_sigma),
    ("simulate on the kinematic plant", _paper_scenario),
    ("cost against the number of wheels (regular N-gon of omni wheels; mpc in quick mode "
     "up to N = 8)", _wheel_counts),
)


def run(quick: bool) -> str:
    return "\n\n".join(f"-- {title}\n{fn(quick)}" for title, fn in SECTIONS)
