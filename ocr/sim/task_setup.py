"""The task of a run, from the ``[robot]`` table's ``task`` and ``axes`` (``--task``, ``--axes``).

A position task keeps today's meaning of ``axes`` (a subset of ``xyz``, the robot model's own
axes). An orientation or pose task reads ``axes`` as tokens of ``x y z rx ry rz``
(:func:`ocr.kinematics.tasks.split_axes`); the robot model keeps the linear letters
(:attr:`ocr.robots.RobotRef.model_axes`), the task all of them. Without ``axes``, a pose task
takes the robot's position axes and the world axes its frame turns about (at most one axis
per joint, linear first); an orientation task the axes its frame turns about.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.exceptions import AxesError
from ocr.keys import suggest
from ocr.kinematics.tasks import ROTATION_LABELS, TASKS, Task, make_task, split_axes
from ocr.robots import RobotModel, RobotRef

__all__ = ["build_task", "default_task_axes", "task_axes_text", "task_of", "task_record"]


def _turning_axes(robot: RobotModel) -> list[int]:
    """World rotation axes (0, 1, 2) the frame turns about near home, most mobile first."""
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    norms = np.zeros(3)
    for _ in range(4):
        qs = pin.integrate(model, robot.q_home, rng.uniform(-0.5, 0.5, model.nv))
        jac = pin.computeFrameJacobian(model, data, qs, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        norms += np.linalg.norm(np.reshape(jac, (6, model.nv))[3:], axis=1)
    return [int(i) for i in np.argsort(-norms, kind="stable")
            if norms[i] > 1e-9 * max(norms.max(), 1.0)]


def default_task_axes(robot: RobotModel, kind: str) -> str:
    """The axes of a task of type ``kind`` on the robot when none are given (see the module
    docstring), as text such as ``"x y z rx ry rz"``.

    Raises:
        AxesError: the arm has no joint left for any rotation axis.
    """
    if kind == "position":
        return robot.axes
    room = robot.nv - (robot.m if kind == "pose" else 0)
    turns = _turning_axes(robot)
    turning = sorted(turns[:max(room, 0)])
    if not turning:
        example = " ".join([*robot.axes[:max(robot.nv - 1, 0)],
                            ROTATION_LABELS[turns[0] if turns else 2]])
        raise AxesError(f"a {kind} task on {robot.name} ({robot.nv} joints, position axes "
                        f"{robot.axes}) leaves no joint for a rotation axis; give --axes "
                        f"(e.g. --axes '{example}') or use --task position")
    rotations = " ".join(ROTATION_LABELS[i] for i in turning)
    return rotations if kind == "orientation" else f"{' '.join(robot.axes)} {rotations}"


def task_axes_text(task: Task) -> str:
    """The axes of a task as the ``[robot] axes`` key writes them (``"x y z rx ry rz"``; a
    position task's letters run together, ``"xz"``, as today)."""
    return "".join(task.labels) if task.kind == "position" else " ".join(task.labels)


def build_task(robot: RobotModel, kind: str = "position", axes: str | None = None,
               model: pin.Model | None = None) -> Task:
    """The task of type ``kind`` on the robot's frame.

    Args:
        robot: The arm (its frame; its axes are a position task's default).
        kind: A name of :data:`ocr.kinematics.tasks.TASKS`.
        axes: The task's axes (default :func:`default_task_axes`).
        model: The Pinocchio model to evaluate it on instead of ``robot.model`` (the plant's,
            for the true error of the log).

    Raises:
        AxesError: an unknown task type or a bad axes string, in one line naming the way out.
    """
    name = str(kind).strip().lower()
    if name not in TASKS:
        raise AxesError(f"unknown task {kind!r}; {suggest(name, TASKS, 'choose among')} "
                        "(--task, or [robot] task)")
    if name == "position" and axes is None:
        axes = robot.axes
    if axes is None:
        axes = default_task_axes(robot, name)
    options = {} if model is None else {"model": model}
    try:
        if name == "pose" and not split_axes(axes, robot.nv)[1].size:
            raise AxesError(f"pose axes {axes!r} name no rotation axis; add some of rx ry rz, "
                            "or use --task position")
        return make_task(name, robot, axes, **options)
    except AxesError as exc:
        if "--task" in str(exc):
            raise
        raise AxesError(f"{exc} (--axes, or [robot] axes)") from None


def task_of(ref: RobotRef, robot: RobotModel, model: pin.Model | None = None) -> Task:
    """The task a :class:`~ocr.robots.RobotRef` names, on its loaded robot (or another model
    of the same structure: the plant's)."""
    axes = ref.axes if ref.task_kind != "position" else robot.axes
    return build_task(robot, ref.task_kind, axes, model)


def task_record(task: Task) -> dict:
    """The task as stored in a run's metadata: type, axes, labels, units and the scale [m]
    weighing a radian (:attr:`~ocr.kinematics.tasks.Task.weights`)."""
    return {"kind": task.kind, "axes": task_axes_text(task), "labels": list(task.labels),
            "units": list(task.units), "scale": float(task.scale)}
