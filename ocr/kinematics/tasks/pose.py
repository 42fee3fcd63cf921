"""Pose task: the frame's position and orientation, any subset of the six world axes.

The error stacks the position part (:mod:`.position`) over the orientation part
(:mod:`.orientation`), both in world axes: ``e = (x_d − x, log(R_d Rᵀ))`` on the chosen axes,
in m then rad, with J, N, H and b stacked alike from one kinematics pass. The errors keep their
physical units; :attr:`Task.weights` (1 on linear axes, ``scale`` [m] on rotational ones) is the
one place where a radian is weighed as metres.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.kinematics.tasks.axes import LINEAR_LABELS, ROTATION_LABELS, split_axes
from ocr.kinematics.tasks.base import ROTATION_SCALE, Task, TaskState
from ocr.kinematics.tasks.orientation import AngularPart
from ocr.kinematics.tasks.position import LinearPart
from ocr.kinematics.tasks.so3 import slerp
from ocr.kinematics.tasks.targets import PoseTarget
from ocr.robots.model import RobotModel

__all__ = ["PoseTask"]


class PoseTask(Task):
    """Position and orientation of one frame.

    Args:
        robot: The arm; its frame is the default.
        axes: Any subset of ``x y z rx ry rz`` (default all six), e.g. ``"xz ry"``.
        model: Pinocchio model to use instead of ``robot.model`` (same structure).
        frame_id: Frame to use instead of ``robot.frame_id``.
        scale: Metres per radian [m] of :attr:`weights` (default :data:`ROTATION_SCALE`).

    Targets are :class:`PoseTarget` (full 3-D position; the task takes its axes).
    """

    kind = "pose"

    def __init__(self, robot: RobotModel, axes: str | None = None,
                 model: pin.Model | None = None, frame_id: int | None = None,
                 scale: float = ROTATION_SCALE) -> None:
        self._bind(robot, model, frame_id)
        lin, rot = split_axes("xyz rxryrz" if axes is None else axes, self.model.nv)
        self.linear = LinearPart(self.model.nv, lin) if lin.size else None
        self.angular = AngularPart(self.model.nv, rot) if rot.size else None
        self.labels = tuple(LINEAR_LABELS[i] for i in lin) + tuple(ROTATION_LABELS[i] for i in rot)
        self.units = ("m",) * lin.size + ("rad",) * rot.size
        self.scale = float(scale)
        self._lin_axes = lin

    @staticmethod
    def _position_terms(linear: LinearPart, jac6, placement, v,
                        target: PoseTarget) -> list[np.ndarray]:
        x, xdot, J, N, H = linear.terms(jac6, placement.translation, v)
        rows = linear.rows
        e = target.x[rows] - x
        edot = target.xd[rows] - xdot
        bias = -N.dot(v) if target.xdd is None else target.xdd[rows] - N.dot(v)
        return [e, edot, J, N, H, bias, xdot]

    def evaluate(self, q: np.ndarray, v: np.ndarray, target: PoseTarget) -> TaskState:
        jac6, placement = self._kinematics(q)
        parts = []
        if self.linear is not None:
            parts.append(self._position_terms(self.linear, jac6, placement, v, target))
        if self.angular is not None:
            parts.append(list(self.angular.terms(jac6, placement.rotation, v,
                                                 target.orientation)))
        if len(parts) == 1:
            e, edot, J, N, H, bias, vel = parts[0]
        else:
            (e, edot, J, N, H, bias, vel) = (
                np.concatenate([p[i] for p in parts], axis=2 if i == 4 else 0) for i in range(7))
        return TaskState(e, edot, J, N, H, bias, placement.homogeneous.copy(), vel)

    def first_order(self, q: np.ndarray, v: np.ndarray, target: PoseTarget
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        jac6, placement = self._kinematics(q)
        parts = []
        if self.linear is not None:
            x, xdot, J = self.linear.first_order(jac6, placement.translation, v)
            rows = self.linear.rows
            parts.append((target.x[rows] - x, target.xd[rows] - xdot, J))
        if self.angular is not None:
            parts.append(self.angular.first_order(jac6, placement.rotation, v,
                                                  target.orientation)[:3])
        if len(parts) == 1:
            return parts[0]
        e, edot, J = (np.concatenate([p[i] for p in parts]) for i in range(3))
        return e, edot, J

    def measure(self, q: np.ndarray) -> np.ndarray:
        """Frame placement (world from frame) as a (4, 4) homogeneous matrix."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).homogeneous.copy()

    def hold(self, q: np.ndarray) -> PoseTarget:
        placement = self.measure(q)
        return PoseTarget.fixed(placement[:3, 3], placement[:3, :3])

    def interpolate(self, start: PoseTarget, end: PoseTarget, s: float, sd: float = 0.0,
                    sdd: float = 0.0) -> PoseTarget:
        """Straight line for the origin, geodesic for the rotation, on one time scaling s."""
        x0 = np.asarray(start.x, dtype=float)
        delta = np.asarray(end.x, dtype=float) - x0
        rot, w, dw = slerp(start.rotation, end.rotation, s, sd, sdd)
        return PoseTarget(x0 + delta * s, delta * sd, delta * sdd, rot, w, dw)
