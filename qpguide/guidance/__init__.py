"""Guidance laws: one module per law, one registry."""

from qpguide.guidance.base import PRIORITIES, TASK_NAMES, GuidanceLaw, TaskGuidance
from qpguide.guidance.registry import (
    available_controllers,
    controller_class,
    make_controller,
    register,
)

__all__ = ["PRIORITIES", "TASK_NAMES", "GuidanceLaw", "TaskGuidance", "available_controllers",
           "controller_class", "make_controller", "register"]
