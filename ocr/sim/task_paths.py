"""Desired motions of orientation and pose tasks: a position path and an orientation path.

A pose task's target (:class:`~ocr.kinematics.tasks.PoseTarget`) joins the position part, any
trajectory of :mod:`ocr.sim.trajectories` on the task's linear axes (the circle of
``ocr run ARM``), and an orientation part, one of:

- :class:`FixedOrientation`: a fixed rotation, by default the start orientation (``hold``, the
  default of a pose task: the tool keeps the orientation it starts with);
- :class:`KeyOrientations`: key orientations joined by geodesics on SO(3) (``R₀ exp(s φ)``,
  :func:`ocr.kinematics.tasks.so3.slerp`, the interpolation of the orientation tasks) timed
  by the minimum-jerk ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``, at rest at each key, as
  :class:`~ocr.sim.trajectories.MinimumJerk` times its waypoints.

In a ``[trajectory]`` table the orientation part is the sub-table ``[trajectory.orientation]``
(:func:`make_task_trajectory`). Rotations are world from frame; a ``turn`` is a rotation
vector [rad] in world axes applied to the start orientation, ``R = exp(turn) R₀``; ``rpy``
is an absolute roll, pitch, yaw [rad] (``pinocchio.rpy.rpyToMatrix``).
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from typing import cast

import numpy as np
import pinocchio as pin

from ocr.control.base import Target
from ocr.exceptions import TrajectoryError
from ocr.keys import suggest
from ocr.kinematics.tasks import OrientationTarget, PoseTarget, Task
from ocr.kinematics.tasks.so3 import slerp
from ocr.sim.trajectories import TaskTrajectory, _number, _vector
from ocr.sim.trajectory_spec import make_trajectory

__all__ = ["ORIENTATION_TYPES", "FixedOrientation", "KeyOrientations", "OrientationPath",
           "OrientationTrajectory", "PoseTrajectory", "TaskLog", "TaskPath", "make_orientation",
           "make_task_trajectory"]

_KEYS: dict[str, tuple[str, ...]] = {
    "hold": (),
    "fixed": ("turn", "rpy"),
    "keys": ("turns", "rpy", "durations", "duration", "hold"),
}
ORIENTATION_TYPES: tuple[str, ...] = tuple(_KEYS)
"""Names accepted as ``type`` of ``[trajectory.orientation]``."""


class OrientationPath(abc.ABC):
    """A desired orientation of the frame over time (world frame)."""

    @abc.abstractmethod
    def __call__(self, t: float) -> OrientationTarget:
        """Rotation, world angular velocity [rad/s] and acceleration [rad/s²] at t [s]."""


class FixedOrientation(OrientationPath):
    """A fixed rotation (3, 3): zero rates."""

    def __init__(self, rotation: np.ndarray) -> None:
        self.rotation = _rotation(rotation, "rotation")

    def __call__(self, t: float) -> OrientationTarget:
        return OrientationTarget.fixed(self.rotation)

    def __repr__(self) -> str:
        return f"FixedOrientation(rpy={pin.rpy.matrixToRpy(self.rotation).round(6).tolist()})"


class KeyOrientations(OrientationPath):
    """Geodesics through key rotations, each segment minimum-jerk timed, the last key held.

    Segment i is ``slerp(R_i, R_{i+1}, s(τ))``, ``τ = (t − t_i) / T_i``: at rest at every key.

    Args:
        rotations: Key rotations, of shape (k, 3, 3), k >= 2 (world from frame).
        durations: Segment durations [s] (k − 1,), each > 0, or one total [s] split over the
            segments in proportion to their angles.
        hold: Dwell [s] at each key before leaving it.

    Attributes:
        duration: ``sum(durations) + k * hold`` [s].
    """

    def __init__(self, rotations: np.ndarray, durations: float | Sequence[float],
                 hold: float = 0.0) -> None:
        rots = np.asarray(rotations, dtype=float)
        if rots.ndim != 3 or rots.shape[1:] != (3, 3) or rots.shape[0] < 2:
            raise TrajectoryError("key orientations need at least two rotations; give e.g. "
                                  "turns = [[0, 0, 0], [0, 0, 0.3]]")
        self.rotations = np.array([_rotation(r, "key rotation") for r in rots])
        angles = np.array([np.linalg.norm(pin.log3(a.T @ b))
                           for a, b in zip(rots[:-1], rots[1:], strict=True)])
        if np.ndim(durations) == 0:
            total = _number(durations, "duration", positive=True)
            if angles.sum() < 1e-12:
                raise TrajectoryError("the key orientations are all the same; give distinct "
                                      "turns, or use type = \"fixed\"")
            seg = total * angles / angles.sum()
            seg = np.where(seg > 0, seg, 1e-9)
        else:
            seg = _vector(durations, "durations", rots.shape[0] - 1)
            if np.any(seg <= 0):
                raise TrajectoryError(f"orientation durations must be > 0 s, got {seg.tolist()}")
        self.durations = seg
        self.hold = _number(hold, "hold", nonnegative=True)
        self.starts = self.hold * np.arange(1, seg.size + 1) + np.cumsum(seg) - seg
        self.duration = float(seg.sum() + rots.shape[0] * self.hold)

    def __call__(self, t: float) -> OrientationTarget:
        i = int(np.searchsorted(self.starts, t, side="right")) - 1
        if i < 0:
            return OrientationTarget.fixed(self.rotations[0])
        T = self.durations[i]
        tau = (t - self.starts[i]) / T
        if tau >= 1.0:
            return OrientationTarget.fixed(self.rotations[i + 1])
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / T**2
        return OrientationTarget(*slerp(self.rotations[i], self.rotations[i + 1], s, ds, dds))

    def __repr__(self) -> str:
        return f"KeyOrientations(keys={len(self.rotations)}, durations={self.durations.tolist()})"


def _rotation(value, what: str) -> np.ndarray:
    r = np.asarray(value, dtype=float)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)) or \
            not np.allclose(r.T @ r, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
        raise TrajectoryError(f"{what} is not a rotation matrix")
    return r


def _turns(value, what: str, count: int | None = None) -> np.ndarray:
    """Rows of 3 finite numbers [rad] (``count`` of them when given)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros((0, 0))
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)) or \
            (count is not None and arr.shape[0] != count):
        raise TrajectoryError(f"orientation {what} {value!r} must be "
                              + ("rows of " if count is None else "")
                              + "3 finite numbers [rad] (x, y, z), e.g. [0, 0, 0.3]")
    return arr


def make_orientation(spec: dict | None, start: np.ndarray) -> OrientationPath:
    """The orientation part of a ``[trajectory.orientation]`` table (None: hold the start).

    Types and keys: ``hold`` (the start orientation); ``fixed``: ``turn = [a, b, c]`` (world
    rotation vector from the start [rad]) or ``rpy = [r, p, y]`` (absolute [rad]); ``keys``:
    ``turns = [[...], ...]`` (k rows, each from the start) or ``rpy = [[...], ...]``
    (absolute), one of ``durations`` (k − 1) [s] or ``duration`` (total [s], split by angle),
    ``hold`` [0 s].

    Args:
        spec: The table.
        start: The start orientation R₀ (3, 3).

    Raises:
        TrajectoryError: unknown type or key (with the nearest one), bad values.
    """
    params = dict(spec or {})
    kind = str(params.pop("type", "hold")).strip().lower()
    if kind not in _KEYS:
        raise TrajectoryError(f"unknown orientation type {kind!r} in [trajectory.orientation]; "
                              f"{suggest(kind, ORIENTATION_TYPES)}")
    for key in params:
        if key not in _KEYS[kind]:
            raise TrajectoryError(f"unknown key {key!r} for a {kind} orientation in "
                                  f"[trajectory.orientation]; {suggest(str(key), _KEYS[kind])}")
    if kind == "hold":
        return FixedOrientation(start)
    if ("turn" in params or "turns" in params) == ("rpy" in params):
        what = "turn" if kind == "fixed" else "turns"
        raise TrajectoryError(f"a {kind} orientation needs exactly one of {what} (from the start "
                              "orientation, world axes) or rpy (absolute) [rad]")
    if kind == "fixed":
        if "rpy" in params:
            return FixedOrientation(pin.rpy.rpyToMatrix(*_turns(params["rpy"], "rpy", 1)[0]))
        return FixedOrientation(pin.exp3(_turns(params["turn"], "turn", 1)[0]) @ start)
    rows = _turns(params.get("turns", params.get("rpy")), "turns" if "turns" in params else "rpy")
    rots = np.array([pin.rpy.rpyToMatrix(*r) for r in rows] if "rpy" in params
                    else [pin.exp3(r) @ start for r in rows])
    if ("durations" in params) == ("duration" in params):
        raise TrajectoryError("key orientations need exactly one of durations (one per segment) "
                              "or duration (total, split by angle) [s]")
    timing = params["durations"] if "durations" in params else params["duration"]  # one of them
    return KeyOrientations(rots, timing, params.get("hold", 0.0))


class OrientationTrajectory:
    """The desired motion of an orientation task: ``t [s] → OrientationTarget``; it has no
    position part (:attr:`position` is None)."""

    position = None

    def __init__(self, orientation: OrientationPath) -> None:
        self.orientation = orientation

    def __call__(self, t: float) -> OrientationTarget:
        return self.orientation(t)

    def __repr__(self) -> str:
        return f"OrientationTrajectory({self.orientation!r})"


class PoseTrajectory:
    """The desired motion of a pose task: ``t [s] → PoseTarget``.

    Args:
        position: The position part on the task's linear axes (``t → Target``, m_lin wide),
            or None for a task without linear axes.
        orientation: The orientation part.
        rows: The task's linear axes (indices of x, y, z), of shape (m_lin,).
        rest: The frame's start position (3,) [m]: the axes the task does not track.
    """

    def __init__(self, position: TaskTrajectory | Callable[[float], Target] | None,
                 orientation: OrientationPath, rows: np.ndarray, rest: np.ndarray) -> None:
        self.position, self.orientation = position, orientation
        self.rows = np.asarray(rows, dtype=int)
        self.rest = np.asarray(rest, dtype=float).copy()

    def position_part(self, t: float) -> Target:
        """The position part alone, on the linear axes (for the workspace check)."""
        if self.position is None:
            raise TrajectoryError("this pose path has no position part (no linear axes)")
        return self.position(t)

    def __call__(self, t: float) -> PoseTarget:
        x, xd, xdd = self.rest.copy(), np.zeros(3), np.zeros(3)
        if self.position is not None:
            p = self.position(t)
            x[self.rows], xd[self.rows] = p.x, p.xd
            if p.xdd is not None:
                xdd[self.rows] = p.xdd
        o = self.orientation(t)
        return PoseTarget(x, xd, xdd, o.rotation, o.angular_velocity, o.angular_acceleration)

    def __repr__(self) -> str:
        return f"PoseTrajectory(position={self.position!r}, orientation={self.orientation!r})"


def _parts(task: Task) -> tuple[np.ndarray, np.ndarray]:
    """Indices (0, 1, 2) of the task's linear and rotational axes."""
    lin = getattr(task, "linear", None)
    rot = getattr(task, "angular", None)
    return (np.zeros(0, dtype=int) if lin is None else np.asarray(lin.axes, dtype=int),
            np.zeros(0, dtype=int) if rot is None else np.asarray(rot.axes, dtype=int))


def make_task_trajectory(spec: dict, task: Task, placement: pin.SE3) -> TaskPath:
    """The desired motion of any task from a ``[trajectory]`` table.

    A position task reads the table as :func:`~ocr.sim.trajectory_spec.make_trajectory` does
    (and has no orientation part). An orientation or pose task reads its position part the
    same way on its linear axes (none for an orientation task: the table then needs no
    ``type``) and its orientation part from the sub-table ``orientation``
    (:func:`make_orientation`; default: hold the start orientation).

    Args:
        spec: The table.
        task: The run's task.
        placement: The frame's start placement (world from frame).

    Raises:
        TrajectoryError: a bad table, in one line naming the way out.
    """
    params = dict(spec)
    orientation = params.pop("orientation", None)
    if orientation is not None and not isinstance(orientation, dict):
        raise TrajectoryError("[trajectory] orientation must be a table, e.g. "
                              "[trajectory.orientation] type = \"keys\"")
    lin, _ = _parts(task)
    start = np.asarray(placement.translation, dtype=float)
    if task.kind == "position":
        if orientation is not None:
            raise TrajectoryError("[trajectory.orientation] needs an orientation or pose task; "
                                  "set [robot] task = \"pose\" (--task pose) or remove it")
        return make_trajectory(params, task.m, start[lin])
    path = make_orientation(orientation, np.asarray(placement.rotation, dtype=float))
    if task.kind == "orientation" or not lin.size:
        extra = [k for k in params if k != "type"]
        if extra:
            raise TrajectoryError(f"the {task.kind} task has no position axes: [trajectory] "
                                  f"key {extra[0]!r} has nothing to move; keep only "
                                  "[trajectory.orientation]")
        if task.kind == "orientation":
            return OrientationTrajectory(path)
        return PoseTrajectory(None, path, lin, start)
    position = make_trajectory(params, lin.size, start[lin])
    return PoseTrajectory(position, path, lin, start)


TaskPath = TaskTrajectory | PoseTrajectory | OrientationTrajectory
"""The desired motion of any task: ``t [s] → the task's target``."""


class TaskLog:
    """What the log records of an orientation or pose task, per sample (m columns each):

    - ``x``, ``x_d``: on linear axes the frame position [m]; on rotational axes the rotation
      from the start orientation R₀ as a world rotation vector, ``log(R R₀ᵀ)`` and
      ``log(R_d R₀ᵀ)`` [rad] (for reading; the error is ``e = log(R_d Rᵀ)``, not x_d − x);
    - ``xd_d``: the target's linear velocity [m/s] and world angular velocity [rad/s];
    - ``pose_d`` (12,): the target's full position (3) [m] and rotation (9, row-major).

    Args:
        task: The task (its axes).
        start: The frame's start placement: R₀, and the position an orientation task's
            ``pose_d`` records (it has no position target).
    """

    def __init__(self, task: Task, start: pin.SE3) -> None:
        self.lin, self.rot = _parts(task)
        self.start_t = np.asarray(start.rotation, dtype=float).T.copy()
        self.rest = np.asarray(start.translation, dtype=float).copy()
        self.m = task.m

    def desired(self, target: PoseTarget | OrientationTarget
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, xd_d, pose_d)`` of a target."""
        x_d, xd_d = np.empty(self.m), np.empty(self.m)
        nl = self.lin.size
        pos: np.ndarray | None = getattr(target, "x", None)  # (an orientation target: none)
        if nl:  # a task with linear axes reads a pose target
            pose = cast(PoseTarget, target)
            x_d[:nl], xd_d[:nl] = pose.x[self.lin], pose.xd[self.lin]
        x_d[nl:] = pin.log3(target.rotation @ self.start_t)[self.rot]
        xd_d[nl:] = np.asarray(target.angular_velocity)[self.rot]
        pose_d = np.concatenate([self.rest if pos is None else pos,
                                 np.asarray(target.rotation).reshape(9)])
        return x_d, xd_d, pose_d

    def actual(self, placement: pin.SE3) -> np.ndarray:
        """``x`` of a frame placement."""
        nl = self.lin.size
        out = np.empty(self.m)
        out[:nl] = placement.translation[self.lin]
        out[nl:] = pin.log3(placement.rotation @ self.start_t)[self.rot]
        return out

    @staticmethod
    def angle(target: PoseTarget | OrientationTarget, placement: pin.SE3) -> float:
        """The rotation angle ``|log(R_d Rᵀ)|`` [rad] between target and frame, all axes."""
        return float(np.linalg.norm(pin.log3(target.rotation @ placement.rotation.T)))
