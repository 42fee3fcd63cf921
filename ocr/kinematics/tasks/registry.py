"""The task types by name: a new task is one module plus one entry here."""

from __future__ import annotations

from collections.abc import Callable

from ocr.exceptions import AxesError
from ocr.keys import suggest
from ocr.kinematics.tasks.base import Task
from ocr.kinematics.tasks.orientation import OrientationTask
from ocr.kinematics.tasks.pose import PoseTask
from ocr.kinematics.tasks.position import PositionTask
from ocr.robots.model import RobotModel

__all__ = ["TASKS", "make_task"]

TASKS: dict[str, Callable[..., Task]] = {
    "position": PositionTask,
    "orientation": OrientationTask,
    "pose": PoseTask,
}
"""Task types by the name given to ``--task``."""


def make_task(kind: str, robot: RobotModel, axes: str | None = None, **options) -> Task:
    """A task of type ``kind`` on the robot's frame (``options``: the type's own arguments,
    e.g. ``model``, ``frame_id``, ``scale``).

    Raises:
        AxesError: unknown kind (with the nearest name) or an invalid axis selection.
    """
    try:
        cls = TASKS[str(kind).strip().lower()]
    except KeyError:
        raise AxesError(f"unknown task {kind!r}; {suggest(str(kind), TASKS, 'tasks')}"
                        ) from None
    return cls(robot, axes, **options)
