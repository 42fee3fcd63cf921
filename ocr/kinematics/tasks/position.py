"""Position task: the frame origin on a subset of the world axes x, y, z (today's task).

``e = x_d − x(q)``, ``ė = ẋ_d − J v``, ``J = ∂x/∂q`` (world axes), ``N = ∂(J v)/∂q``,
``H[c, k] = ∂J_c/∂q_k = ω_min(c,k) × J_max(c,k)`` (see :mod:`ocr.kinematics.task`) and
``b = ẍ_d − N v``. The arithmetic is that of :meth:`TaskKinematics.compute`, operation for
operation, so the numbers are bit for bit today's.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.kinematics.task import _axes_slice, _hessian_gather
from ocr.kinematics.tasks.base import Task, TaskState
from ocr.kinematics.tasks.targets import PositionTarget, PositionTargetLike
from ocr.robots.model import RobotModel, parse_axes

__all__ = ["LinearPart", "PositionTask"]


class LinearPart:
    """The frame origin's terms on given world axes, from a (6, n) world-aligned Jacobian.

    Args:
        n: Number of joints.
        axes: Sorted indices of the world axes, of shape (m,).
    """

    def __init__(self, n: int, axes: np.ndarray) -> None:
        self.axes = np.asarray(axes, dtype=int)
        self.rows = _axes_slice(self.axes)
        self._gather = _hessian_gather(n, self.axes)
        self._flat = (n, n * len(self.axes))
        self._nm = (n, len(self.axes))

    def first_order(self, jac6: np.ndarray, translation: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, J v, J)`` on the axes."""
        J = jac6[self.rows].copy()
        return translation[self.rows].copy(), J.dot(v), J

    def terms(self, jac6: np.ndarray, translation: np.ndarray, v: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(x, J v, J, N, H)`` on the axes, H of shape (n, n, m)."""
        x = translation[self.rows].copy()
        # hess[c, k, i] = (ω_min(c,k) × J_max(c,k))[axes[i]], of shape (n, n, m).
        g = jac6.take(self._gather)
        hess = g[0] * g[1]
        hess -= g[2] * g[3]
        hess = hess.transpose(1, 2, 0) if self._nm[1] > 1 else hess.reshape(self._nm[0], -1, 1)
        J = jac6[self.rows].copy()
        N = np.dot(v.reshape(1, -1), hess.reshape(self._flat)).reshape(self._nm).T
        return x, J.dot(v), J, N, hess


class PositionTask(Task):
    """The frame origin on a subset of x, y, z.

    Args:
        robot: The arm; its frame and axes are the defaults.
        axes: Task axes, a subset of ``"xyz"`` (default ``robot.axes``).
        model: Pinocchio model to use instead of ``robot.model`` (same structure).
        frame_id: Frame to use instead of ``robot.frame_id``.

    Targets are ``ocr.control.Target(x, xd, xdd)`` or :class:`PositionTarget` on the task
    axes (m,).
    """

    kind = "position"

    def __init__(self, robot: RobotModel, axes: str | None = None,
                 model: pin.Model | None = None, frame_id: int | None = None) -> None:
        self._bind(robot, model, frame_id)
        names, index = (robot.axes, robot.axis_index) if axes is None else \
            parse_axes(axes, self.model.nv)
        self.axes = names
        self.labels = tuple(names)
        self.units = ("m",) * len(names)
        self.linear = LinearPart(self.model.nv, index)

    def evaluate(self, q: np.ndarray, v: np.ndarray, target: PositionTargetLike) -> TaskState:
        jac6, placement = self._kinematics(q)
        x, xdot, J, N, H = self.linear.terms(jac6, placement.translation, v)
        e = target.x - x
        edot = target.xd - xdot
        bias = -N.dot(v) if target.xdd is None else target.xdd - N.dot(v)
        return TaskState(e, edot, J, N, H, bias, x, xdot)

    def first_order(self, q: np.ndarray, v: np.ndarray, target: PositionTargetLike
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        jac6, placement = self._kinematics(q)
        x, xdot, J = self.linear.first_order(jac6, placement.translation, v)
        return target.x - x, target.xd - xdot, J

    def measure(self, q: np.ndarray) -> np.ndarray:
        """Frame position on the task axes [m] (m,)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data,
                                        self.frame_id).translation[self.linear.rows].copy()

    def hold(self, q: np.ndarray) -> PositionTarget:
        m = len(self.labels)
        return PositionTarget(self.measure(q), np.zeros(m), np.zeros(m))

    def interpolate(self, start: PositionTargetLike, end: PositionTargetLike, s: float,
                    sd: float = 0.0, sdd: float = 0.0) -> PositionTarget:
        """``x₀ + (x₁ − x₀) s`` with velocity ``(x₁ − x₀) ṡ`` and acceleration ``(x₁ − x₀) s̈``."""
        delta = np.asarray(end.x, dtype=float) - np.asarray(start.x, dtype=float)
        return PositionTarget(np.asarray(start.x, dtype=float) + delta * s, delta * sd,
                              delta * sdd)

