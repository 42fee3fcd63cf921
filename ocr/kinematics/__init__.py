"""Kinematics of the task: the task seam (:mod:`ocr.kinematics.tasks`: position, orientation
and pose tasks, what every controller reads) and the frame's position kinematics on chosen
Cartesian axes (:class:`TaskKinematics`, for default paths, checks and logs)."""

from ocr.kinematics.task import PositionState, TaskKinematics

__all__ = ["PositionState", "TaskKinematics"]
