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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.robots.model import RobotModel

__all__ = ["TaskKinematics", "TaskState"]


class TaskState(NamedTuple):
    """Task kinematics at one state (q, v)."""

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
        self._upper = np.triu(np.ones((n, n), dtype=bool))[:, :, None]

    def _frame_jacobian(self, q: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return pin.getFrameJacobian(self.model, self.data, self.frame_id,
                                    pin.LOCAL_WORLD_ALIGNED)

    def position(self, q: np.ndarray) -> np.ndarray:
        """Frame position on the task axes [m], of shape (m,)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation[self.axes].copy()

    def full_position(self, q: np.ndarray) -> np.ndarray:
        """Frame position in world coordinates [m], of shape (3,)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian [m/rad], of shape (m, n)."""
        return self._frame_jacobian(q)[self.axes].copy()

    def compute(self, q: np.ndarray, v: np.ndarray) -> TaskState:
        """All task quantities at (q, v) from one kinematics pass."""
        jac6 = self._frame_jacobian(q)
        lin, ang = jac6[:3], jac6[3:]
        # cross[a, b] = ω_a × J_b, of shape (n, n, 3); keep only the task axes.
        cross = np.cross(ang.T[:, None, :], lin.T[None, :, :])[:, :, self.axes]
        hess = np.where(self._upper, cross, cross.transpose(1, 0, 2))
        J = lin[self.axes].copy()
        x = self.data.oMf[self.frame_id].translation[self.axes].copy()
        N = np.tensordot(v, hess, axes=(0, 0)).T
        return TaskState(x=x, xdot=J @ v, J=J, N=N, H=hess)
