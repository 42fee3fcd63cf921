"""Which robot, as one value: the source (built-in name or URDF path), frame, task, axes, locks
and gravity.

The ``[robot]`` table of an experiment, the command line's ROBOT and --frame/--axes/--lock/
--gravity, and the metadata stored with results all become a :class:`RobotRef`; it loads the
:class:`~ocr.robots.model.RobotModel` and writes itself back as a table, so a saved run reloads
exactly the robot it ran on.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ocr.exceptions import RobotError
from ocr.robots.model import RobotModel, load_robot
from ocr.robots.registry import ROBOTS, is_urdf_path

__all__ = ["RobotRef", "is_urdf_path"]


@dataclass(frozen=True)
class RobotRef:
    """A robot and its task, as given (not yet loaded).

    Attributes:
        source: Built-in name (``"panda"``, ``"planar-7"``) or URDF path (absolute once
            resolved).
        frame: End-effector frame, or None for the robot's default.
        axes: Task axes, or None for the default: a subset of ``"xyz"`` for a position task;
            tokens of ``x y z rx ry rz`` for a pose task (``"xyz rx ry rz"``), of ``rx ry rz``
            (or ``x y z``) for an orientation task. The robot model keeps the linear part (its
            ``axes``); the task takes all of them (:mod:`ocr.sim.task_setup`).
        lock: Joints to lock with their values [rad or m], or None for the built-in's default
            locks (``()`` locks nothing).
        gravity: Gravity in the world frame [m/s^2], or None for (0, 0, -9.81).
        task: Task type (``"position"``, ``"orientation"``, ``"pose"``), or None for position.
    """

    source: str
    frame: str | None = None
    axes: str | None = None
    lock: tuple[tuple[str, float], ...] | None = None
    gravity: tuple[float, float, float] | None = None
    task: str | None = None

    @property
    def task_kind(self) -> str:
        """The task type, ``"position"`` when none is given."""
        return (self.task or "position").strip().lower()

    @property
    def model_axes(self) -> str | None:
        """The axes of the robot model: the linear letters of :attr:`axes` for an orientation
        or pose task (None when there are none: the robot's default), else :attr:`axes`."""
        if self.axes is None or self.task_kind == "position":
            return self.axes
        tokens = re.findall(r"r?[xyz]", re.sub(r"[\s,+]", "", self.axes.lower()))
        if self.task_kind == "orientation":
            return None
        linear = "".join(t for t in tokens if len(t) == 1)
        return linear or None

    @property
    def is_path(self) -> bool:
        """Whether the source is a URDF file."""
        return is_urdf_path(self.source)

    @classmethod
    def create(cls, source: str | Path, *, frame: str | None = None, axes: str | None = None,
               lock: Mapping[str, float] | list[str] | tuple | None = None,
               gravity: Any = None, base_dir: Path | None = None,
               task: str | None = None) -> RobotRef:
        """A reference from loose values: a lock as a mapping or a list of names (locked at 0),
        a relative path resolved against ``base_dir`` (default: the working directory)."""
        text = str(source)
        if is_urdf_path(source):
            path = Path(text).expanduser()
            text = str(((base_dir or Path.cwd()) / path).resolve())
        locks: tuple[tuple[str, float], ...] | None = None
        if isinstance(lock, Mapping):
            locks = tuple((str(k), float(v)) for k, v in lock.items())
        elif lock is not None:
            locks = tuple((str(k[0]), float(k[1])) if isinstance(k, (tuple, list))
                          else (str(k), 0.0) for k in lock)
        g = None
        if gravity is not None:
            try:
                g = tuple(float(x) for x in gravity)
            except (TypeError, ValueError):
                g = ()
            if len(g) != 3:
                raise RobotError(f"gravity {gravity!r} is not a 3-vector; give e.g. 0 0 -9.81")
        kind = None if task is None or str(task).strip().lower() in ("", "position") \
            else str(task).strip().lower()
        return cls(text, frame or None, axes or None, locks, g,  # type: ignore[arg-type]
                   kind)

    @classmethod
    def from_table(cls, table: Mapping[str, Any], base_dir: Path | None = None) -> RobotRef:
        """From a ``[robot]`` table (``name`` or ``path``, ``frame``, ``task``, ``axes``,
        ``lock``, ``gravity``; other keys such as ``q0`` are ignored here).

        Raises:
            RobotError: the table names no robot.
        """
        source = table.get("path") or table.get("name")
        if not source:
            raise RobotError("[robot] needs name (a built-in) or path (a URDF file)")
        if table.get("path") and not is_urdf_path(source):
            source = str(Path(str(source)).resolve() if base_dir is None
                         else (base_dir / str(source)).resolve())
        return cls.create(source, frame=table.get("frame"), axes=table.get("axes"),
                          lock=table.get("lock"), gravity=table.get("gravity"),
                          base_dir=base_dir, task=table.get("task"))

    def to_table(self) -> dict[str, Any]:
        """The ``[robot]`` table of this reference (only the keys that are set)."""
        out: dict[str, Any] = {"path" if self.is_path else "name": self.source}
        if self.frame is not None:
            out["frame"] = self.frame
        if self.task is not None:
            out["task"] = self.task
        if self.axes is not None:
            out["axes"] = self.axes
        if self.lock is not None:
            out["lock"] = dict(self.lock)
        if self.gravity is not None:
            out["gravity"] = list(self.gravity)
        return out

    def load(self) -> RobotModel:
        """The robot model (validated URDF, locks applied, frame and axes checked).

        Raises:
            OcrError: a one-line error naming what is wrong with the robot.
        """
        source: str | Path = Path(self.source) if self.is_path else self.source
        return load_robot(source, frame=self.frame, axes=self.model_axes,
                          lock=None if self.lock is None else dict(self.lock),
                          gravity=self.gravity)

    def resolved(self, robot: RobotModel, task_axes: str | None = None) -> RobotRef:
        """This reference with the frame, axes and locks the loaded ``robot`` actually uses,
        so that it reloads the same robot even if the defaults change (``task_axes``: the
        axes of an orientation or pose task, e.g. ``"x y z rx ry rz"``, in place of the
        robot's)."""
        locks = self.lock
        if locks is None:
            spec = ROBOTS.get(self.source)
            locks = tuple(spec.lock) if spec else ()
        axes = robot.axes if task_axes is None or self.task is None else task_axes
        return RobotRef(self.source, robot.frame, axes, tuple(locks), self.gravity, self.task)
