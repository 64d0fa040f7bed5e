"""Everything ``qpguide check-model`` prints about a robot model, one section per layer.

The kinematics and Lemma 1 (:func:`qpguide.robot.describe.describe_robot`),
the dynamics and the designed low-level loops
(:func:`qpguide.lowlevel.describe.describe_dynamics`), the traction limits
(:mod:`qpguide.limits`) and the contact-physics model
(:mod:`qpguide.sim.plants.mujoco_model`), each written by the layer that owns
it and put together here.
"""

from __future__ import annotations

import numpy as np

from qpguide.errors import ModelError
from qpguide.limits import traction_acceleration_limit, traction_model
from qpguide.lowlevel.describe import describe_dynamics
from qpguide.robot.describe import describe_robot
from qpguide.robot.model import Robot

__all__ = ["describe_model", "describe_traction", "describe_contact"]


def _values(a: np.ndarray, unit: str) -> str:
    if np.allclose(a, a[0], rtol=1e-12, atol=0):
        return f"{a[0]:.4g} {unit} (every wheel)"
    return "[" + ", ".join(f"{v:.4g}" for v in a) + f"] {unit}"


def describe_traction(robot: Robot) -> str:
    """The traction acceleration limits of ``a_max="traction"``, with their assumptions."""
    a = traction_acceleration_limit(robot)
    tm = traction_model(robot)
    T = float(robot.qdot_max[0] / a[0])
    mu = tm.mu
    return "\n".join([
        f"traction (rigid body, no slip, Coriolis and centripetal forces left out; mu {mu:.3g}):",
        f"  wheel accelerations within {_values(a, 'rad/s^2')} keep every wheel within mu N "
        f"for any combination (a_max=\"traction\"; spin-up to qdot_max in {T:.3f} s)",
        f"  static normal loads {_values(tm.static_load, 'N')}: ground force at most "
        f"{_values(mu * tm.static_load, 'N')} at rest"])


def describe_contact(robot: Robot) -> str:
    """The MuJoCo model the contact-physics plant generates (or loads) for ``robot``."""
    try:
        from qpguide.sim.plants.mujoco_model import build_model

        return build_model(robot).describe()
    except ModelError as exc:
        return f"contact physics: INVALID: {exc}"


def describe_model(robot: Robot) -> str:
    """The full text of ``qpguide check-model`` for ``robot``."""
    parts = [describe_robot(robot)]
    if not robot.singular:
        parts.append(describe_dynamics(robot))
        if robot.dynamics is not None:
            try:
                parts.append(describe_traction(robot))
            except ModelError as exc:
                parts.append(f"traction: INVALID: {exc}")
            parts.append(describe_contact(robot))
    return "\n".join(parts)
