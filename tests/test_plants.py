"""Plants are objects: built once with their options, reused, equal to the keyword spelling."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import qpguide
from qpguide import make_controller, make_plant, simulate
from qpguide.sim.plants import PLANTS, plant_options
from qpguide.sim.plants.dynamic import DynamicPlant
from tests.factories import PAPER_POSE0, paper_reference, volksbot


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_a_plant_object_gives_what_the_keyword_spelling_gives(plant: str) -> None:
    robot = volksbot()
    opts = {"lowlevel": "computed_torque", "pose_noise": (0.002, 0.001), "seed": 5} \
        if plant == "dynamic" else {}
    c = make_controller("sigma", robot)
    a = simulate(robot, c, paper_reference(), PAPER_POSE0, 0.5, plant=plant, **opts)
    obj = make_plant(plant, robot, **opts)
    b = simulate(robot, c, paper_reference(), PAPER_POSE0, 0.5, plant=obj)
    again = simulate(robot, c, paper_reference(), PAPER_POSE0, 0.5, plant=obj)  # reused
    for r in (b, again):
        np.testing.assert_array_equal(a.pose, r.pose)
        np.testing.assert_array_equal(a.qdot_cmd, r.qdot_cmd)
        assert r.meta["plant"] == plant
        assert set(r.signals) == set(a.signals)


def test_plant_objects_check_their_robot_and_their_options() -> None:
    robot = volksbot()
    other = qpguide.load_robot(robot.source)
    plant = DynamicPlant(robot, "pid")
    c = make_controller("sigma", robot)
    with pytest.raises(qpguide.OptionError, match="built for robot"):
        simulate(other, c, paper_reference(), PAPER_POSE0, 0.1, plant=plant)
    with pytest.raises(qpguide.OptionError, match="when building it"):
        simulate(robot, c, paper_reference(), PAPER_POSE0, 0.1, plant=plant, delay=0.01)
    with pytest.raises(qpguide.UnknownOptionError, match="pose_nois.*pose_noise"):
        make_plant("dynamic", robot, pose_nois=(0.0, 0.0))
    with pytest.raises(qpguide.OptionError, match="compiled: must be true or false"):
        make_plant("dynamic", robot, compiled="no")
    with pytest.raises(qpguide.OptionError, match="feedback"):
        make_plant("dynamic", robot, feedback="gps")
    with pytest.raises(qpguide.OptionError, match="only with feedback='odometry\\+camera'"):
        make_plant("dynamic", robot, camera_rate=30.0)
    # Options that depend on the period are checked when a run starts.
    late = make_plant("dynamic", robot, delay=0.0005)
    with pytest.raises(qpguide.OptionError, match="delay: must be a whole number"):
        simulate(robot, c, paper_reference(), PAPER_POSE0, 0.1, plant=late)


def test_every_plant_lists_its_options() -> None:
    assert set(PLANTS) >= {"kinematic", "dynamic"}
    assert plant_options("kinematic") == ()
    opts = plant_options("dynamic")
    for name in ("lowlevel", "lowlevel_options", "lowlevel_rate", "motor", "substeps",
                 "compiled", "pose_noise", "delay", "seed", "params", "feedback",
                 "camera_rate", "camera_delay", "camera_noise", "camera_gain"):
        assert name in opts


def test_command_line_version_and_module_entry_point() -> None:
    out = subprocess.run([sys.executable, "-m", "qpguide", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == f"qpguide {qpguide.__version__}"
