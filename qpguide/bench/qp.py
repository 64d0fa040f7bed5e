"""Time per step of ``exact`` and ``lexqp`` beside ``sigma``, on saturated steps.

The states of the paper scenario while ``lexqp`` saturates (so it solves its QP on every
call), in closed-loop order, several passes: ``lexqp`` with OSQP set up once, rebuilt
from scratch through ``qpsolvers``, DAQP's hierarchical mode, and OSQP's own level 1.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qpguide.bench.timing import MODELS, PAPER_POSE0, Timing, time_calls
from qpguide.guidance.base import GuidanceLaw
from qpguide.guidance.lexqp import LexQPGuidance
from qpguide.guidance.lexqp.osqp_ import OsqpBackend
from qpguide.guidance.registry import make_controller
from qpguide.references import circle
from qpguide.robot.loader import load_robot
from qpguide.robot.model import Robot
from qpguide.sim.simulate import simulate
from qpguide.util.text_table import format_table

__all__ = ["run", "VARIANTS"]


VARIANTS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("sigma", "sigma", {}),
    ("exact", "exact", {}),
    ("lexqp, OSQP set up once, warm-started", "lexqp", {"solver": "osqp"}),
    ("lexqp, qpsolvers/OSQP from scratch", "lexqp", {"solver": "qpsolvers:osqp"}),
    ("lexqp, DAQP hierarchical", "lexqp", {"solver": "daqp-hierarchical"}),
)
"""(row label, registry name, options)."""


def _saturated_states(robot: Robot, priority: str) -> list[tuple[float, tuple[float, ...]]]:
    """``(t, pose)`` of the paper scenario at the steps where ``lexqp`` saturates."""
    c = make_controller("lexqp", robot, priority=priority)
    res = simulate(robot, c, circle(1.0, 0.2), PAPER_POSE0, 30.0, 0.01)
    ks = np.flatnonzero(res.saturated)
    return [(float(res.t[k]), tuple(float(v) for v in res.pose[k])) for k in ks]


def _time_law(c: GuidanceLaw, states: list[tuple[float, tuple[float, ...]]], passes: int
              ) -> Timing:
    ref = circle(1.0, 0.2)
    seq = states * passes
    c.reset()

    def call(i: int) -> object:
        t, pose = seq[i]
        return c.command(t, pose, ref)

    return time_calls(call, len(seq), warmup=0)


def _time_level1(c: LexQPGuidance, states: list[tuple[float, tuple[float, ...]]], passes: int
                 ) -> Timing:
    """OSQP's ``update`` + ``solve`` of level 1 on the same problems (``lexqp``'s core)."""
    backend = OsqpBackend(c.constraint_rows, c.high_priority)
    ref = circle(1.0, 0.2)
    lo, hi = -np.ones(c.robot.n_wheels), np.ones(c.robot.n_wheels)
    data = []
    for t, pose in states:
        pffx, pffy, pfbx, pfby, wff, wfb, _, _ = c.task_terms(t, pose, ref)
        data.append(np.array([pffx + pfbx, pffy + pfby, wff + wfb]))
    seq = data * passes

    def call(i: int) -> object:
        return backend.level1(seq[i], lo, hi)

    return time_calls(call, len(seq), warmup=0)


def run(quick: bool) -> str:
    passes = 2 if quick else 10
    rows: list[list[str]] = []
    for model in ("volksbot", "youbot"):
        robot = load_robot(MODELS / f"{model}.toml")
        for priority in ("position", "heading"):
            states = _saturated_states(robot, priority)
            tag = f"N={robot.n_wheels} {model}, {priority}"
            base = math.nan
            for label, name, opts in VARIANTS:
                c = make_controller(name, robot, priority=priority, **opts)
                tm = _time_law(c, states, passes)
                if name == "sigma":
                    base = tm.median
                rows.append([f"{label} ({tag})", f"{tm.median * 1e6:.1f}", f"{tm.p99 * 1e6:.1f}",
                             f"{tm.median / base:.2f}", str(c.fallbacks)])
            tm = _time_level1(LexQPGuidance(robot, priority), states, passes)
            rows.append([f"  of which OSQP update+solve, level 1 ({tag})",
                         f"{tm.median * 1e6:.1f}", f"{tm.p99 * 1e6:.1f}",
                         f"{tm.median / base:.2f}", "-"])
            rows.append(["", "", "", "", ""])
    table = format_table(["per step, saturated steps of the paper scenario", "median [us]",
                          "p99 [us]", "/ sigma", "fallbacks"], rows[:-1])
    note = ("lexqp solves a QP on every timed step (all are saturated); "
            f"{passes} passes over each state sequence, in closed-loop order.")
    return f"{table}\n{note}"
