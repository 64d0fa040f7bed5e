"""Robot models: parameters and loading, kinematics (``M``, ``J``), Lemma 1 analysis."""

from qpguide.robot.analysis import Lemma1Analysis, top_speed, translational_polygon
from qpguide.robot.loader import load_robot, parse_robot
from qpguide.robot.model import Robot, Wheel

__all__ = ["Lemma1Analysis", "Robot", "Wheel", "load_robot", "parse_robot", "top_speed",
           "translational_polygon"]
