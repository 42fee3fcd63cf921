"""Robots: the registry of built-in arms, URDF validation, and the task-carrying model."""

from ocr.robots.model import AXES, RobotModel, load_robot, parse_axes
from ocr.robots.registry import ROBOTS, RobotSpec, get_spec

__all__ = ["AXES", "ROBOTS", "RobotModel", "RobotSpec", "get_spec", "load_robot", "parse_axes"]
