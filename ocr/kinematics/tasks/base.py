"""The task seam: what a controller needs from a task, whatever its error space.

A task maps the joint state (q, v) and a target to an error ``e`` of m components and its
derivatives. With the sign convention ``J = −∂e/∂q`` (a position task's J is ``∂x/∂q``), the
torque ``τ = Jᵀ F`` with ``F = K e`` is minus the gradient of the potential ``½ eᵀ K e``:

- ``e`` (m,) in the task's own error space, ``ė`` (m,) its exact time derivative along the
  motion (the target moves with t, the arm with v);
- ``J = −∂e/∂q`` (m, n) and, since e depends on q and t only, ``∂ė/∂v = −J``;
- ``N = −∂ė/∂q`` at fixed v and t (m, n), including the target's rate term when it depends on q;
- ``H[c, k, i] = ∂J[i, c]/∂q_k`` (n, n, m), so that ``∂(Jᵀ F)/∂q = H @ F`` at fixed F;
- the bias ``b`` (m,) of ``ë = −J q̈ + b``: ``b = −N v + ∂ė/∂t`` (operational-space and IK
  baselines solve ``J q̈ = b + K_d ė + K_p e``).

Derivatives in q are in the tangent space (n = nv): columns are directions of
``pinocchio.integrate``. Every concrete task evaluates all of this from one kinematics pass.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from ocr.robots.model import RobotModel

__all__ = ["ROTATION_SCALE", "Task", "TaskState"]

ROTATION_SCALE = 0.1
"""Default length ``L`` [m] that weighs rotations as metres: an error of θ rad counts as
``L θ`` m (a point at L from the rotation axis moves that far). It enters only where axes of
both kinds are combined (:attr:`Task.weights`: costs, least-squares metrics, default gains
``K_rot = L² K_lin``); errors, Jacobians and logs stay in m and rad."""


class TaskState(NamedTuple):
    """A task evaluated at one state (q, v) and target."""

    e: np.ndarray
    """Error in the task's error space (m,): m on linear axes, rad on rotational ones."""
    edot: np.ndarray
    """Its exact time derivative ``ė`` (m,) [m/s, rad/s]."""
    J: np.ndarray
    """Task Jacobian ``−∂e/∂q`` (m, n)."""
    N: np.ndarray
    """``−∂ė/∂q`` at fixed v and t (m, n); for a position task ``∂(J v)/∂q``."""
    H: np.ndarray
    """``H[c, k, i] = ∂J[i, c]/∂q_k`` (n, n, m)."""
    bias: np.ndarray
    """``b`` of ``ë = −J q̈ + b`` (m,) [m/s², rad/s²]."""
    value: np.ndarray
    """Measured task value for logging: position (m,) [m], rotation (3, 3), pose (4, 4)."""
    velocity: np.ndarray
    """Measured velocity on the task axes (m,): linear [m/s] and angular (world) [rad/s]."""

    def dJtF_dq(self, force: np.ndarray) -> np.ndarray:
        """``∂(J(q)ᵀ F)/∂q`` at fixed F (m,), of shape (n, n)."""
        return self.H @ force


class Task(abc.ABC):
    """A task on one frame of a Pinocchio model, evaluated with the task's own data.

    Attributes:
        model: The Pinocchio model (the controller's own, possibly perturbed).
        data: Its data, owned by the task (one task per thread).
        frame_id: The frame's index.
        m: Number of error components.
        n: Number of joints (nv).
        labels: Axis labels, e.g. ``("x", "z")`` or ``("rx", "ry", "rz")``.
        units: Their units, ``"m"`` or ``"rad"``.
    """

    kind: str = "task"
    """Registry name of the task type."""
    model: pin.Model
    data: pin.Data
    frame_id: int
    labels: tuple[str, ...]
    units: tuple[str, ...]
    scale: float = ROTATION_SCALE

    @property
    def m(self) -> int:
        """Number of error components (task axes)."""
        return len(self.labels)

    @property
    def n(self) -> int:
        """Number of joints (tangent-space dimension nv)."""
        return self.model.nv

    @property
    def weights(self) -> np.ndarray:
        """Metres per unit of each axis (m,): 1 on linear axes, :attr:`scale` on rotational ones;
        ``weights * e`` is in metres."""
        return np.array([1.0 if u == "m" else self.scale for u in self.units])

    def _bind(self, robot: RobotModel, model: pin.Model | None, frame_id: int | None) -> None:
        """Set :attr:`model` (``robot.model`` unless given), its own :attr:`data` and
        :attr:`frame_id` (``robot.frame_id`` unless given): the start of every constructor."""
        self.model = robot.model if model is None else model
        self.data = self.model.createData()
        self.frame_id = robot.frame_id if frame_id is None else int(frame_id)

    def _kinematics(self, q: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
        """One pass: the frame's (6, n) Jacobian in world-aligned axes and its placement."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        placement = pin.updateFramePlacement(model, data, self.frame_id)
        jac6 = pin.getFrameJacobian(model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return (jac6 if jac6.ndim == 2 else jac6.reshape(6, model.nv)), placement

    @abc.abstractmethod
    def evaluate(self, q: np.ndarray, v: np.ndarray, target: Any) -> TaskState:
        """Every task quantity at (q, v) against ``target`` (the task's target type)."""

    def first_order(self, q: np.ndarray, v: np.ndarray, target: Any
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(e, ė, J)`` only (a PID needs no second-order terms); subclasses may skip work."""
        state = self.evaluate(q, v, target)
        return state.e, state.edot, state.J

    def error(self, q: np.ndarray, target: Any) -> np.ndarray:
        """The error e (m,) at q (for references and logs)."""
        return self.first_order(q, np.zeros(self.n), target)[0]

    @abc.abstractmethod
    def measure(self, q: np.ndarray) -> np.ndarray:
        """The measured task value at q (see :attr:`TaskState.value`)."""

    @abc.abstractmethod
    def hold(self, q: np.ndarray) -> Any:
        """A target at rest where the error at q is zero (hold the current value)."""

    @abc.abstractmethod
    def interpolate(self, start: Any, end: Any, s: float, sd: float = 0.0, sdd: float = 0.0
                    ) -> Any:
        """The target at time scaling s between two key targets, with consistent rates.

        Args:
            start, end: Key targets (their velocities are ignored).
            s, sd, sdd: s(t) ∈ [0, 1] and its first two time derivatives [1/s, 1/s²]; e.g. the
                minimum-jerk ``s = 10τ³ − 15τ⁴ + 6τ⁵``, τ = (t − t₀)/T.
        """

    def __repr__(self) -> str:
        return f"{type(self).__name__}(frame={self.model.frames[self.frame_id].name!r}, " \
               f"axes={' '.join(self.labels)!r})"
