"""Task kinematics: position, Jacobian and their derivatives on the chosen Cartesian axes."""

from ocr.kinematics.task import TaskKinematics, TaskState

__all__ = ["TaskKinematics", "TaskState"]
