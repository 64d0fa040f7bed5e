"""Plain-text description of a robot's kinematics and its Lemma 1 analysis.

The first part of ``qpguide check-model``; the dynamics, the low-level loops
and the contact settings are described by the layers that own them and
put together by :func:`qpguide.analysis.model_check.describe_model`.
"""

from __future__ import annotations

import math

import numpy as np

from qpguide.robot.model import Robot

__all__ = ["describe_robot", "describe_wheels", "matrix_lines"]


def matrix_lines(name: str, A: np.ndarray) -> list[str]:
    """``name =`` and one line per row of ``A``, as ``check-model`` prints matrices."""
    lines = [f"{name} ="]
    for row in np.atleast_2d(A):
        lines.append("  [" + ", ".join(f"{v: .6f}" for v in row) + "]")
    return lines


def describe_wheels(robot: Robot) -> list[str]:
    """The robot's name, source and description, and one line per wheel (numbered 1..N)."""
    out = [f"robot: {robot.name} ({robot.source})"]
    if robot.description:
        out.append(f"  {robot.description}")
    out.append(f"wheels: {robot.n_wheels}")
    for h, w in enumerate(robot.wheels):
        out.append(
            f"  [{h + 1}] b = ({w.position[0]: .4f}, {w.position[1]: .4f}) m, hub axis "
            f"{w.hub_axis_deg:7.2f} deg, gamma {w.gamma_deg:6.1f} deg, rho {w.radius:.4f} m, "
            f"qdot_max {w.qdot_max:.3f} rad/s"
        )
    return out


def describe_robot(robot: Robot) -> str:
    """The Lemma 1 analysis and the speed limits, as ``check-model`` prints them."""
    a = robot.analysis
    out = describe_wheels(robot)
    out += matrix_lines("M (eq. 8)", robot.M)
    out += matrix_lines("J (qdot = J xi)", robot.J)
    out.append("Lemma 1:")
    for h, (c, ok) in enumerate(zip(a.cos_gamma, a.c1_ok, strict=True)):
        out.append(f"  C.1 wheel {h + 1}: cos(gamma) = {c:.6f}  {'ok' if ok else 'VIOLATED'}")
    sv = ", ".join(f"{s:.6g}" for s in a.singular_values)
    out.append(f"  C.2 rank(M) = {a.rank} (singular values {sv})  "
               f"{'ok' if a.c2_ok else 'VIOLATED'}")
    out.append(f"  condition number of J: {a.condition_number:.6g}")
    orth = "yes" if a.ma_orthogonal else "NO"
    out.append(f"  Ma orthogonal to span(Ml): {orth} (|P Ma|/|Ma| = {a.ma_projection_M:.3g} "
               f"on M, {a.ma_projection_J:.3g} on J)")
    if a.singular:
        out.append("SINGULAR: " + "; ".join(a.problems()))
        return "\n".join(out)
    out.append("speed limits under the wheel bound (zero yaw rate for translation):")
    out.append(f"  top translational speed, best direction: {a.top_speed_best:.4f} m/s "
               f"at {math.degrees(a.best_direction):.1f} deg (body frame)")
    out.append(f"  largest speed reachable in every direction: {a.top_speed_isotropic:.4f} m/s "
               f"(worst direction {round(math.degrees(a.worst_direction), 1) + 0.0:.1f} deg)")
    out.append(f"  top yaw rate at zero translation: {a.top_yaw_rate:.4f} rad/s = "
               f"{math.degrees(a.top_yaw_rate):.1f} deg/s")
    return "\n".join(out)
