"""The paper's experiment (Sec. IV, Fig. 4) on the kinematic plant: what the paper claims.

Volksbot, circle of radius 1 m at 0.2 m/s, constant heading, wheels limited to 8.7 rad/s,
an initial pose that saturates the wheels for several seconds.
"""

from __future__ import annotations

import math

import pytest

from qpguide import compute_metrics, make_controller, simulate
from qpguide.metrics import RunMetrics
from tests.factories import PAPER_POSE0, paper_reference, volksbot

POSITION_ONLY = (-1.0, -1.0, 0.0)  # the heading starts on its reference


def _metrics(name: str, priority: str, pose0: tuple[float, float, float]) -> RunMetrics:
    robot = volksbot()
    c = make_controller(name, robot, priority=priority)
    return compute_metrics(simulate(robot, c, paper_reference(), pose0, 30.0, 0.01))


@pytest.mark.parametrize("priority", ["position", "heading"])
def test_high_priority_task_converges_first_and_both_converge(priority: str) -> None:
    m = _metrics("sigma", priority, PAPER_POSE0)
    assert m.first == priority
    assert m.final_e_r < 0.01 and m.final_e_phi < 0.01
    assert m.max_bound_ratio <= 1.0
    assert m.saturated_fraction * 30.0 > 3.0  # saturated for several seconds


@pytest.mark.parametrize("priority", ["position", "heading"])
def test_sigma_keeps_the_decoupling_when_only_the_position_is_disturbed(priority: str) -> None:
    m = _metrics("sigma", priority, POSITION_ONLY)
    # No yaw rate is commanded; what remains is round-off of J^+ J (~1e-16 rad).
    assert m.peak_e_phi < 1e-12


def test_clipping_breaks_the_decoupling() -> None:
    m = _metrics("clip", "position", POSITION_ONLY)
    assert m.max_bound_ratio <= 1.0
    # The heading error grows from zero although only the position was disturbed.
    assert m.growth_e_phi > math.radians(10)


def test_unsaturated_law_violates_the_wheel_bound() -> None:
    assert _metrics("unsaturated", "position", PAPER_POSE0).max_bound_ratio > 5
