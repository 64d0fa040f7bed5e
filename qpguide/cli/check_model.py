"""The ``check-model`` verb: the full description of a regular model, the cause of a singular
one (without ``J`` when some ``cos(gamma)`` is 0, and without the speed limits and
dynamics, which do not exist for it).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from qpguide.robot.describe import describe_wheels, matrix_lines
from qpguide.robot.model import Robot

__all__ = ["check_model", "describe_singular", "singular_causes"]

PARALLEL_TOL = 1e-9
"""Rows of ``M`` whose sine of the angle between them is below this drive along one line."""


def check_model(file: str | Path, overrides: dict[str, Any]) -> int:
    """Print the check of the model ``file``; 0 if regular, 1 if singular."""
    from qpguide.analysis.model_check import describe_model
    from qpguide.robot.loader import load_robot

    robot = load_robot(file, analysis_only=True, overrides=overrides)
    if robot.singular:
        print(describe_singular(robot))
        return 1
    print(describe_model(robot))
    return 0


def _same_line(M: np.ndarray) -> list[tuple[int, int]]:
    """Pairs of wheels (0-based) whose rows of ``M`` are parallel: they push along one line."""
    norm = np.linalg.norm(M, axis=1)
    return [(h, k) for h, k in itertools.combinations(range(len(M)), 2)
            if norm[h] > 0 and norm[k] > 0
            and np.linalg.norm(np.cross(M[h], M[k])) / (norm[h] * norm[k]) < PARALLEL_TOL]


def singular_causes(robot: Robot) -> list[str]:
    """What makes ``robot`` singular, one sentence per cause, each with its remedy."""
    a = robot.analysis
    out = []
    bad = [h for h, ok in enumerate(a.c1_ok) if not ok]
    if bad:
        which = ", ".join(str(h + 1) for h in bad)
        gammas = ", ".join(dict.fromkeys(f"{robot.wheels[h].gamma_deg:g}" for h in bad))
        out.append(f"wheel{'s' if len(bad) > 1 else ''} {which}: C.1 violated: gamma = "
                   f"{gammas} deg, so cos(gamma) = 0: the rollers roll along the direction "
                   "the wheel drives, so its speed does not follow from the chassis motion "
                   "and J, which divides by cos(gamma), does not exist. Use a roller angle "
                   "with |gamma| < 90 deg.")
    if a.c2_ok:
        return out + list(a.numeric)
    if bad:
        omni = Robot.from_wheels(robot.name, [replace(w, gamma_deg=0.0) if h in bad else w
                                              for h, w in enumerate(robot.wheels)],
                                 analysis_only=True)
        if not omni.singular:  # the C.2 failure comes from the same roller angles
            out[-1] += (" (That also makes rank(M) < 3 here; with gamma = 0 on "
                        f"{'that wheel' if len(bad) == 1 else 'those wheels'} the model is "
                        "regular.)")
            return out
    if a.rank < 2:
        out.append(f"C.2 violated: rank(M) = {a.rank}: the wheel speeds determine only "
                   f"{a.rank} of the 3 components of the chassis twist. Spread the wheels "
                   "around the chassis and turn their hub axes in different directions.")
        return out
    _, _, vt = np.linalg.svd(robot.M)
    vx, vy, w = vt[-1]
    reach = max(max(math.hypot(*wh.position) for wh in robot.wheels), 1e-3)
    if abs(w) * reach <= 1e-9 * math.hypot(vx, vy):
        heading = round(math.degrees(math.atan2(vy, vx)) % 180.0, 1) % 180.0
        out.append("C.2 violated: rank(M) = 2: every wheel drives perpendicular to the "
                   f"direction {heading:.1f} deg (body frame), so the chassis can translate "
                   "along it without turning any wheel. Turn a hub axis (or change a roller "
                   "angle) so that some wheel drives along that direction.")
        return out
    px, py = round(-vy / w, 4) + 0.0, round(vx / w, 4) + 0.0
    pairs = _same_line(robot.M)
    lines = (f"wheels {pairs[0][0] + 1} and {pairs[0][1] + 1} push along the same line, and it "
             "and the lines of the other wheels" if pairs else
             "the lines along which the wheels push")
    move = f"wheel {pairs[0][1] + 1}" if pairs else "a wheel"
    out.append(f"C.2 violated: rank(M) = 2: {lines} all pass through the point ({px:.4f}, "
               f"{py:.4f}) m (body frame), so the chassis can rotate about it without "
               f"turning any wheel. Move {move}, or turn its hub axis, so that its line "
               "misses that point.")
    return out


def describe_singular(robot: Robot) -> str:
    """What ``check-model`` prints for a singular model."""
    a = robot.analysis
    out = describe_wheels(robot)
    out += matrix_lines("M (eq. 8)", robot.M)
    if all(a.c1_ok):
        out += matrix_lines("J (qdot = J xi)", robot.J)
    out.append("Lemma 1:")
    for h, ok in enumerate(a.c1_ok):
        out.append(f"  C.1 wheel {h + 1}: cos(gamma) != 0  {'ok' if ok else 'VIOLATED'}")
    sv = ", ".join(f"{s:.3g}" for s in a.singular_values)
    out.append(f"  C.2 rank(M) = {a.rank} (needs 3; singular values {sv})  "
               f"{'ok' if a.c2_ok else 'VIOLATED'}")
    out.append("SINGULAR: the guidance laws need a regular model; no speed limits, dynamics "
               "or low-level loops are computed for this one.")
    out += [f"  - {c}" for c in singular_causes(robot)]
    return "\n".join(out)
