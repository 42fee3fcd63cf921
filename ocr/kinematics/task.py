"""Task kinematics on the chosen Cartesian axes, with analytical derivatives.

For the frame origin ``p(q)`` restricted to the task axes (m of them):

- ``x = p(q)`` (m,), ``J = ∂x/∂q`` (m, n) in world axes;
- the kinematic Hessian ``H[c, k] = ∂J[:, c]/∂q_k`` (n, n, m), from which
  ``N = ∂(J q̇)/∂q = Σ_c q̇_c H[c]`` (m, n) and ``∂(Jᵀ F)/∂q = Σ_i F_i H[..., i]`` (n, n).

For 1-dof joints along a serial support chain, with ``ω_c`` the world angular-velocity column of
joint c (zero for prismatic joints) and ``J_c`` the linear column of the frame origin,
``∂J_c/∂q_k = ω_min(c,k) × J_max(c,k)``: joint ``min(c, k)`` is the ancestor, whose rotation
turns the descendant's column and the lever arm alike. One kinematics pass
(``computeJointJacobians``) gives everything; the Hessian costs O(n²) vectorised products.

Hot path (see docs/performance.md): the task axes are a sorted subset of xyz, hence a slice;
the cross products of the Hessian are gathered from the 6 x n Jacobian with one precomputed
``take`` (the entries ``ω_a,p J_b,r`` and ``ω_a,r J_b,p`` for a = min(c, k), b = max(c, k)) and
combined as ``ω_p J_r - ω_r J_p``, the same arithmetic as ``np.cross``, so the results are
bit-for-bit those of the direct formula.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.robots.model import RobotModel

__all__ = ["TaskKinematics", "PositionState"]


class PositionState(NamedTuple):
    """The frame's position kinematics at one state (q, v) (what :class:`TaskKinematics` gives;
    a :class:`~ocr.kinematics.tasks.PositionTask` gives the same numbers as a task)."""

    x: np.ndarray
    """Frame position on the task axes [m], of shape (m,)."""
    xdot: np.ndarray
    """Frame velocity ``J v`` on the task axes [m/s], of shape (m,)."""
    J: np.ndarray
    """Task Jacobian ``∂x/∂q`` [m/rad], of shape (m, n)."""
    N: np.ndarray
    """``∂(J q̇)/∂q`` [m/(rad s)], of shape (m, n)."""
    H: np.ndarray
    """Kinematic Hessian ``H[c, k, i] = ∂J[i, c]/∂q_k``, of shape (n, n, m)."""

    def dJtF_dq(self, force: np.ndarray) -> np.ndarray:
        """``∂(J(q)ᵀ F)/∂q`` at fixed F [N], of shape (n, n)."""
        return self.H @ force


def _axes_slice(axes: np.ndarray) -> slice | np.ndarray:
    """The task-axis indices as a slice when they form a progression (always, for sorted xyz)."""
    idx = [int(i) for i in axes]
    step = idx[1] - idx[0] if len(idx) > 1 else 1
    if step > 0 and idx == list(range(idx[0], idx[-1] + 1, step)):
        return slice(idx[0], idx[-1] + 1, step)
    return np.asarray(axes, dtype=int)


def _hessian_gather(n: int, axes: np.ndarray) -> np.ndarray:
    """Flat indices into the (6, n) frame Jacobian, of shape (4, m, n, n).

    For ``H[c, k, i] = (ω_a × J_b)[axes[i]]`` with a = min(c, k), b = max(c, k) and
    p, r = axes[i] + 1, axes[i] + 2 (mod 3): rows ``ω_a,p``, ``J_b,r``, ``ω_a,r``, ``J_b,p``.
    The axis index comes first, so H is the (1, 2, 0) transpose of an (m, n, n) array: the
    memory layout the ``np.cross``/``np.where`` formulation produced (``H @ F`` sums in the
    same order).
    """
    c, k = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a, b = np.minimum(c, k)[None], np.maximum(c, k)[None]
    axes = np.asarray(axes, dtype=int)[:, None, None]
    p, r = (axes + 1) % 3, (axes + 2) % 3
    return np.stack([(3 + p) * n + a, r * n + b, (3 + r) * n + a, p * n + b])


class TaskKinematics:
    """Evaluates the task kinematics of a :class:`RobotModel` with its own Pinocchio data.

    Args:
        robot: The arm and its task (frame, axes).
        model: Pinocchio model to use instead of ``robot.model`` (same structure), e.g. the
            controller's own model.
    """

    def __init__(self, robot: RobotModel, model: pin.Model | None = None) -> None:
        self.robot = robot
        self.model = robot.model if model is None else model
        self.data = self.model.createData()
        self.frame_id = robot.frame_id
        self.axes = robot.axis_index
        n = self.model.nv
        self._rows = _axes_slice(self.axes)
        self._gather = _hessian_gather(n, self.axes)
        self._flat = (n, n * len(self.axes))
        self._nm = (n, len(self.axes))

    def _frame_jacobian(self, q: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return self._six(pin.getFrameJacobian(self.model, self.data, self.frame_id,
                                              pin.LOCAL_WORLD_ALIGNED))

    def _six(self, jac6: np.ndarray) -> np.ndarray:
        """The (6, n) frame Jacobian (a one-joint model's comes back as a vector of 6)."""
        return jac6 if jac6.ndim == 2 else jac6.reshape(6, self.model.nv)

    def position(self, q: np.ndarray) -> np.ndarray:
        """Frame position on the task axes [m], of shape (m,)."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        return pin.updateFramePlacement(model, data, self.frame_id).translation[self._rows].copy()

    def full_position(self, q: np.ndarray) -> np.ndarray:
        """Frame position in world coordinates [m], of shape (3,)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian [m/rad], of shape (m, n)."""
        return self._frame_jacobian(q)[self._rows].copy()

    def first_order(self, q: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, J v, J)`` at (q, v) without the Hessian, as :meth:`compute` gives them.

        Returns:
            Position [m] (m,), velocity [m/s] (m,) and Jacobian [m/rad] (m, n).
        """
        model, data, frame, rows = self.model, self.data, self.frame_id, self._rows
        pin.computeJointJacobians(model, data, q)
        x = pin.updateFramePlacement(model, data, frame).translation[rows].copy()
        J = self._six(pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED))
        J = J[rows].copy()
        return x, J.dot(v), J

    def compute(self, q: np.ndarray, v: np.ndarray) -> PositionState:
        """All task quantities at (q, v) from one kinematics pass."""
        model, data, frame, rows = self.model, self.data, self.frame_id, self._rows
        pin.computeJointJacobians(model, data, q)
        x = pin.updateFramePlacement(model, data, frame).translation[rows].copy()
        jac6 = self._six(pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED))
        # hess[c, k, i] = (ω_min(c,k) × J_max(c,k))[axes[i]], of shape (n, n, m).
        g = jac6.take(self._gather)
        hess = g[0] * g[1]
        hess -= g[2] * g[3]
        hess = hess.transpose(1, 2, 0) if self._nm[1] > 1 else hess.reshape(self._nm[0], -1, 1)
        J = jac6[rows].copy()
        N = np.dot(v.reshape(1, -1), hess.reshape(self._flat)).reshape(self._nm).T
        return PositionState(x, J.dot(v), J, N, hess)
