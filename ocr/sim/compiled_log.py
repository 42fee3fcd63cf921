"""The log of an orientation or pose task in the compiled run (:mod:`ocr.sim.compiled_run`).

The compiled loop (``ClosedLoop.set_tracked``, src/native/run.cpp) logs, per sample, the frame's
placement at the true q (translation (3), rotation (9, row-major)); :class:`TrackedLog` turns a
chunk's placements and targets into the columns the Python loop of
:func:`ocr.sim.simulate.simulate` records for such a task: ``e_true`` (the task's error at q,
``OrientationTask.first_order`` / ``PoseTask.first_order``), ``x``, ``x_d``, ``xd_d``,
``pose_d`` and ``angle`` (:class:`~ocr.sim.task_paths.TaskLog`), with the same numpy and
Pinocchio calls on the same operands, so they are the Python loop's to the bit. It also packs the
targets into the arrays the C++ period reads (:func:`ocr.control.compiled._target_arrays`).

:func:`unsupported` says when it cannot stand in for the Python loop's log: a task of another
type, or one of the functions it mirrors replaced.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ocr.kinematics.tasks import OrientationTask, PoseTask
from ocr.kinematics.tasks.base import Task
from ocr.kinematics.tasks.orientation import AngularPart
from ocr.kinematics.tasks.position import LinearPart
from ocr.kinematics.tasks.targets import OrientationTarget, PoseTarget
from ocr.sim.task_paths import FixedOrientation, OrientationTrajectory, PoseTrajectory, TaskLog
from ocr.sim.trajectories import TaskTrajectory

__all__ = ["KINDS", "TrackedLog", "unsupported"]

KINDS = {OrientationTask: 1, PoseTask: 2}
"""The tracked task types (exactly these) and their kind codes (src/native/task_kinematics.hpp)."""
SIZES = {1: (9, 3), 2: (12, 6)}
"""Per kind, the target's value and rate sizes in the C++ period."""
_TARGETS: dict[int, Any] = {1: OrientationTarget, 2: PoseTarget}


def _code() -> dict[str, object]:
    """The functions whose results the log reproduces (a replaced one means the Python loop)."""
    return {"Task.error": Task.error, "Task._kinematics": Task._kinematics,
            "OrientationTask._kinematics": OrientationTask._kinematics,
            "PoseTask._kinematics": PoseTask._kinematics,
            "OrientationTask.first_order": OrientationTask.first_order,
            "PoseTask.first_order": PoseTask.first_order,
            "AngularPart.first_order": AngularPart.first_order,
            "LinearPart.first_order": LinearPart.first_order,
            "TaskLog.desired": TaskLog.desired, "TaskLog.actual": TaskLog.actual,
            "TaskLog.angle": TaskLog.angle}


_ORIGINAL = _code()


def unsupported(task: Any) -> str | None:
    """Why the compiled run cannot log this orientation or pose task, or None."""
    if type(task) not in KINDS:
        return f"a {type(task).__name__} (the compiled log knows the orientation and pose tasks)"
    patched = [name for name, fn in _code().items() if fn is not _ORIGINAL[name]]
    if patched:
        return f"a replaced {', '.join(patched)}"
    return None


class TrackedLog:
    """A run's targets in the C++ layout and its rotational log columns.

    Args:
        task: The logged task (on the plant's model; :func:`unsupported` accepted it).
        tlog: The Python loop's :class:`~ocr.sim.task_paths.TaskLog` of the run.
        steps: The largest chunk's samples (the buffers grow if a chunk is longer).
        log3: ``log3_rows`` of the extension (pin.log3 of each row), or None: pin.log3.
    """

    def __init__(self, task: OrientationTask | PoseTask, tlog: TaskLog, steps: int,
                 log3: Any = None) -> None:
        self.kind = KINDS[type(task)]
        self.tlog, self.m, self._log3 = tlog, task.m, log3
        value, rate = SIZES[self.kind]
        self._sizes = (value, rate)
        self.value, self.rate, self.placement = self._buffers(steps)

    def _buffers(self, samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The chunk's targets (value, rate) and placements, (samples, .) each."""
        value, rate = self._sizes
        return np.zeros((samples, value)), np.zeros((samples, rate)), np.zeros((samples, 12))

    def load(self, k0: int, times: np.ndarray, trajectory: Any) -> bool:
        """Pack the targets at ``times`` (the chunk's samples, from k0) into the chunk's rows;
        False when one is not the task's."""
        if len(times) > len(self.value):
            self.value, self.rate, self.placement = self._buffers(len(times))
        values, rates = self.value[:len(times)], self.rate[:len(times)]
        pose = self.kind == 2
        rot = values[:, 3:] if pose else values
        omega = rates[:, 3:] if pose else rates
        if _fixed(trajectory, pose):  # (vectorised: PoseTrajectory.__call__'s values)
            rotation = np.reshape(trajectory.orientation.rotation, 9)
            rot[:], omega[:] = rotation, 0.0
            if pose:
                values[:, :3], rates[:, :3] = trajectory.rest, 0.0
                if trajectory.position is not None:
                    x, xd, _ = trajectory.position.sample(times)
                    if np.shape(x) != (len(times), trajectory.rows.size):
                        return False
                    values[:, trajectory.rows], rates[:, trajectory.rows] = x, xd
            return True
        cls = _TARGETS[self.kind]
        for i, t in enumerate(times):
            tg: Any = trajectory(float(t))
            if type(tg) is not cls:
                return False
            try:
                rot[i], omega[i] = np.reshape(tg.rotation, 9), tg.angular_velocity
                if pose:
                    values[i, :3], rates[i, :3] = tg.x, tg.xd
            except (ValueError, TypeError):
                return False
        return True

    def _log(self, rotations: np.ndarray) -> np.ndarray:
        """log3 of each (k, 3, 3) rotation, (k, 3)."""
        out = np.empty((len(rotations), 3))
        if self._log3 is not None:
            self._log3(np.ascontiguousarray(rotations).reshape(-1), out.reshape(-1))
        else:
            for i, r in enumerate(rotations):
                out[i] = pin.log3(r)
        return out

    def write(self, k0: int, k1: int, log: dict[str, np.ndarray]) -> None:
        """The log's rows k0..k1 of the chunk loaded at k0: e_true, x, x_d, xd_d, pose_d, angle,
        with the Python loop's numpy products stacked (the same BLAS call per matrix: the same
        bits)."""
        if k1 <= k0:
            return
        tlog, pose = self.tlog, self.kind == 2
        lin, rot = tlog.lin, tlog.rot  # (index arrays)
        k = k1 - k0
        place, values, rates = self.placement[:k], self.value[:k], self.rate[:k]
        trans, rotation = place[:, :3], place[:, 3:].reshape(k, 3, 3)
        desired = (values[:, 3:] if pose else values).reshape(k, 3, 3)
        phi = self._log(np.matmul(desired, rotation.transpose(0, 2, 1)))  # log(R_d Rᵀ)
        nl = lin.size
        true_log, x_log = log["e_true"][k0:k1], log["x"][k0:k1]
        xd_log, xdd_log = log["x_d"][k0:k1], log["xd_d"][k0:k1]
        if nl:
            true_log[:, :nl] = values[:, :3][:, lin] - trans[:, lin]
            x_log[:, :nl] = trans[:, lin]
            xd_log[:, :nl], xdd_log[:, :nl] = values[:, :3][:, lin], rates[:, :3][:, lin]
        if rot.size:
            true_log[:, nl:] = phi[:, rot]
            x_log[:, nl:] = self._log(np.matmul(rotation, tlog.start_t))[:, rot]
            xd_log[:, nl:] = self._log(np.matmul(desired, tlog.start_t))[:, rot]
            xdd_log[:, nl:] = (rates[:, 3:] if pose else rates)[:, rot]
        pose_log = log["pose_d"][k0:k1]
        pose_log[:, :3] = values[:, :3] if pose else tlog.rest
        pose_log[:, 3:] = desired.reshape(k, 9)
        log["angle"][k0:k1] = np.sqrt(np.matmul(phi[:, None, :], phi[:, :, None]).reshape(k))


def _fixed(trajectory: Any, pose: bool) -> bool:
    """Whether the targets are a fixed orientation and (a pose) a sampled position part, by the
    library's own classes."""
    if type(getattr(trajectory, "orientation", None)) is not FixedOrientation \
            or _code_of_paths() != _PATHS:
        return False
    if pose:
        return type(trajectory) is PoseTrajectory and (
            trajectory.position is None or isinstance(trajectory.position, TaskTrajectory))
    return type(trajectory) is OrientationTrajectory


def _code_of_paths() -> tuple:
    return (PoseTrajectory.__call__, OrientationTrajectory.__call__, FixedOrientation.__call__)


_PATHS = _code_of_paths()
