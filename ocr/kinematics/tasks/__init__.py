"""Tasks behind one seam: position, orientation (SO(3)) and pose, with exact derivatives.

See :mod:`ocr.kinematics.tasks.base` for what a task provides and docs/method.md ("Tasks").
"""

from ocr.kinematics.tasks.axes import LINEAR_LABELS, ROTATION_LABELS, split_axes
from ocr.kinematics.tasks.base import ROTATION_SCALE, Task, TaskState
from ocr.kinematics.tasks.orientation import OrientationTask, angular_hessian
from ocr.kinematics.tasks.pose import PoseTask
from ocr.kinematics.tasks.position import PositionTask
from ocr.kinematics.tasks.registry import TASKS, make_task
from ocr.kinematics.tasks.targets import (
    OrientationTarget,
    PoseTarget,
    PositionTarget,
    PositionTargetLike,
)

__all__ = ["LINEAR_LABELS", "ROTATION_LABELS", "ROTATION_SCALE", "TASKS", "OrientationTarget",
           "OrientationTask", "PoseTarget", "PoseTask", "PositionTarget", "PositionTargetLike",
           "PositionTask", "Task", "TaskState", "angular_hessian", "make_task", "split_axes"]
