"""Robots: the registry of built-in arms, URDF validation, the task-carrying model, and the
reference that names a robot and its task."""

from ocr.robots.model import AXES, RobotModel, load_robot, parse_axes
from ocr.robots.ref import RobotRef
from ocr.robots.registry import ROBOTS, RobotSpec, get_spec, is_urdf_path

__all__ = ["AXES", "ROBOTS", "RobotModel", "RobotRef", "RobotSpec", "get_spec", "is_urdf_path",
           "load_robot", "parse_axes"]
