"""Everything ``qpguide check-model`` prints about a robot model, one section per layer.

The kinematics and Lemma 1 (:func:`qpguide.robot.describe.describe_robot`),
the dynamics and the designed low-level loops
(:func:`qpguide.lowlevel.describe.describe_dynamics`), each written by the
layer that owns it and put together here.
"""

from __future__ import annotations

from qpguide.lowlevel.describe import describe_dynamics
from qpguide.robot.describe import describe_robot
from qpguide.robot.model import Robot

__all__ = ["describe_model"]


def describe_model(robot: Robot) -> str:
    """The full text of ``qpguide check-model`` for ``robot``."""
    parts = [describe_robot(robot)]
    if not robot.singular:
        parts.append(describe_dynamics(robot))
    return "\n".join(parts)
