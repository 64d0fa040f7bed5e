"""Plants are objects: built once with their options, reused, equal to the keyword spelling."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import numpy as np
import pytest

import qpguide
from qpguide import make_controller, make_plant, simulate
from qpguide.sim.plants import PLANTS, plant_options
from qpguide.sim.plants.dynamic import DynamicPlant
from tests.factories import PAPER_POSE0, paper_reference, volksbot

OPTIONS: dict[str, dict[str, Any]] = {
    "kinematic": {},
    "dynamic": {"lowlevel": "computed_torque", "pose_noise": (0.002, 0.001), "seed": 5},
    "mujoco": {"lowlevel": "pid", "pose_noise": (0.002, 0.001), "seed": 5,
               "feedback": "odometry+camera", "camera_noise": (0.003, 0.002),
               "floor_friction": 0.5},
}


@pytest.mark.parametrize("plant", ["kinematic", "dynamic", "mujoco"])
def test_a_plant_object_gives_what_the_keyword_spelling_gives(plant: str) -> None:
    robot = volksbot()
    opts = OPTIONS[plant]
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
        for key in a.signals:
            np.testing.assert_array_equal(a.signals[key], r.signals[key])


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


MOTOR_DRIVEN = ("lowlevel", "lowlevel_options", "lowlevel_rate", "motor", "pose_noise", "delay",
                "seed", "params", "actuation_delay", "start_delay", "feedback", "camera_rate",
                "camera_delay", "camera_noise", "camera_gain", "estimate_error")


def test_every_plant_lists_its_options() -> None:
    assert set(PLANTS) >= {"kinematic", "dynamic", "mujoco"}
    assert plant_options("kinematic") == ("actuation_delay", "start_delay", "estimate_error")
    opts = plant_options("dynamic")
    for name in (*MOTOR_DRIVEN, "substeps", "compiled"):
        assert name in opts
    assert "floor_friction" not in opts
    mj = plant_options("mujoco")
    assert set(mj) == {*MOTOR_DRIVEN, "floor_friction"}
    assert len(mj) == len(set(mj))


def test_the_mujoco_plant_checks_its_options() -> None:
    robot = volksbot()
    for name in ("substeps", "compiled"):  # the dynamic plant's own
        with pytest.raises(qpguide.UnknownOptionError, match=f"{name}.*floor_friction"):
            make_plant("mujoco", robot, **{name: 2})
    for bad in (0.0, -0.3, 11.0, "high"):
        with pytest.raises(qpguide.OptionError, match=r"floor_friction: must be a"):
            make_plant("mujoco", robot, floor_friction=bad)
    with pytest.raises(qpguide.OptionError, match="seed: must be an integer >= 0"):
        make_plant("mujoco", robot, seed=np.random.default_rng(0))
    with pytest.raises(qpguide.OptionError, match="only with feedback='odometry\\+camera'"):
        make_plant("mujoco", robot, camera_delay=0.03)
    plant = make_plant("mujoco", robot, floor_friction=0.9, feedback="odometry")
    assert plant.describe()["floor_friction"] == 0.9 and plant.model.mu == 0.9


def test_command_line_version_and_module_entry_point() -> None:
    out = subprocess.run([sys.executable, "-m", "qpguide", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == f"qpguide {qpguide.__version__}"
