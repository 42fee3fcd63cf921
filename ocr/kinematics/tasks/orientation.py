"""Orientation task: the frame's rotation on SO(3), error from the log map in world axes.

With ``R(q)`` the frame's rotation (world from frame), ``R_d`` the target, ``ω = J_ω v`` and
``ω_d`` world angular velocities:

- ``e = log(R_d Rᵀ)`` (3,): the rotation vector that turns the frame onto the target, in
  **world** axes;
- ``A = J_r⁻¹(e)`` (``pin.Jlog3(R_d Rᵀ)``); from ``d/dt (R_d Rᵀ) = [ω_d − E ω]× E`` and
  ``J_l⁻¹(e) E = J_r⁻¹(e)``: ``ė = Aᵀ ω_d − A ω``;
- ``J = −∂e/∂q = A J_ω``, and ``∂ė/∂v = −J``;
- ``N = −∂ė/∂q = Σ_c v_c H[c] + Σ_j J[j] D[j]ᵀ ω_d`` (the target's rate term ``Aᵀ ω_d``
  depends on q through e) with ``D[j] = ∂A/∂e_j`` (:mod:`.so3`);
- ``H[c, k] = ∂J_c/∂q_k = A ∂ω_c/∂q_k − (Σ_j J[j, k] D[j]) ω_c``, where ``∂ω_c/∂q_k =
  ω_k × ω_c`` for an ancestor k < c and 0 otherwise;
- ``b = −N v + ∂ė/∂t`` with ``∂e/∂t = Aᵀ ω_d =: ė_t`` and
  ``∂ė/∂t = D[ė_t]ᵀ ω_d + Aᵀ ω̇_d − D[ė_t] ω`` (``D[u] = Σ_j u_j D[j]``).

Why world axes (not the frame's, as pink and mink use): the position task, its gains and its
logs are in world axes, so a pose task's six axes share one frame and one axis subset means the
same thing for both parts; a rotational subset selects world directions (``rx ry`` holds the
tool's tilt and leaves it free to turn about the world vertical: ``R = exp(θ ẑ) R_d``); and the
angular Jacobian and its Hessian come straight from the world-aligned pass. A frame-axes error
``log(Rᵀ R_d) = Rᵀ e`` has the same norm; only axis subsets and per-axis gains differ.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.kinematics.task import _axes_slice
from ocr.kinematics.tasks.axes import ROTATION_LABELS, split_axes
from ocr.kinematics.tasks.base import ROTATION_SCALE, Task, TaskState
from ocr.kinematics.tasks.so3 import inv_right_jacobian_derivative, slerp
from ocr.kinematics.tasks.targets import OrientationTarget
from ocr.robots.model import RobotModel

__all__ = ["AngularPart", "OrientationTask", "angular_hessian"]


def _cross_gather(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices into a (3, n) array for ``(ω_k × ω_c)_i`` at [i, c, k], of shape
    (4, 3, n, n) (rows ``ω_k,p``, ``ω_c,r``, ``ω_k,r``, ``ω_c,p``, p, r = i + 1, i + 2 mod 3),
    and the mask k < c of shape (n, n, 1)."""
    c, k = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    i = np.arange(3)[:, None, None]
    p, r = (i + 1) % 3, (i + 2) % 3
    gather = np.stack([p * n + k, r * n + c, r * n + k, p * n + c])
    return gather, (k < c)[:, :, None]


def angular_hessian(jac_w: np.ndarray, gather: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> np.ndarray:
    """``∂ω_c/∂q_k`` (n, n, 3) from the (3, n) world angular Jacobian of a serial chain:
    ``ω_k × ω_c`` for k < c (k an ancestor), zero for k ≥ c.

    Args:
        jac_w: The angular rows of the frame's world-aligned Jacobian.
        gather: :func:`_cross_gather` of n, precomputed (the hot path).
    """
    index, lower = _cross_gather(jac_w.shape[1]) if gather is None else gather
    g = jac_w.take(index)
    out = g[0] * g[1]
    out -= g[2] * g[3]
    out = out.transpose(1, 2, 0)
    out *= lower
    return out


class AngularPart:
    """The rotational error terms on given world axes (indices 0, 1, 2 for rx, ry, rz).

    Args:
        n: Number of joints.
        axes: Sorted indices of the rotation axes, of shape (m,).
    """

    def __init__(self, n: int, axes: np.ndarray) -> None:
        self.axes = np.asarray(axes, dtype=int)
        self.rows = _axes_slice(self.axes)  # a slice (a view, no copy) for sorted rx, ry, rz
        self._gather = _cross_gather(n)

    def first_order(self, jac6: np.ndarray, rotation: np.ndarray, v: np.ndarray,
                    target: OrientationTarget
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(e, ė, J, ω)`` on the axes."""
        E = target.rotation @ rotation.T
        phi = pin.log3(E)
        A = pin.Jlog3(E)
        omega = jac6[3:].dot(v)
        edot = A.T.dot(target.angular_velocity) - A.dot(omega)
        rows = self.rows
        return phi[rows], edot[rows], A.dot(jac6[3:])[rows], omega[rows]

    def terms(self, jac6: np.ndarray, rotation: np.ndarray, v: np.ndarray,
              target: OrientationTarget) -> tuple[np.ndarray, ...]:
        """``(e, ė, J, N, H, b, ω)`` on the axes, H of shape (n, n, m)."""
        w_d = np.asarray(target.angular_velocity, dtype=float)
        a_d = target.angular_acceleration
        phi = pin.log3(target.rotation @ rotation.T)
        A, D = inv_right_jacobian_derivative(phi)
        jac_w = jac6[3:]
        n = jac_w.shape[1]
        J = A.dot(jac_w)
        omega = jac_w.dot(v)
        edot = A.T.dot(w_d) - A.dot(omega)
        # H[c, k, i] = (A ∂ω_c/∂q_k)_i − Σ_j J[j, k] (D[j] ω_c)_i
        H = angular_hessian(jac_w, self._gather).dot(A.T)
        H -= J.T.dot((D @ jac_w).reshape(3, 3 * n)).reshape(n, 3, n).transpose(2, 0, 1)
        N = v.dot(H.reshape(n, 3 * n)).reshape(n, 3).T
        bias = -N.dot(v)
        if w_d.any():  # the target's rates: −∂(Aᵀ ω_d)/∂q and ∂ė/∂t
            N += w_d.dot(D).T.dot(J)
            D_t = A.T.dot(w_d).dot(D.reshape(3, 9)).reshape(3, 3)
            bias = D_t.T.dot(w_d) - D_t.dot(omega) - N.dot(v)
        if a_d is not None:
            bias += A.T.dot(a_d)
        r = self.rows
        return phi[r], edot[r], J[r], N[r], H[:, :, r], bias[r], omega[r]


class OrientationTask(Task):
    """The frame's orientation on a subset of the world rotation axes.

    Args:
        robot: The arm; its frame is the default.
        axes: Rotational axes, e.g. ``"xyz"`` or ``"rx ry"`` (default all three).
        model: Pinocchio model to use instead of ``robot.model`` (same structure).
        frame_id: Frame to use instead of ``robot.frame_id``.
        scale: Metres per radian [m] of :attr:`weights` (default :data:`ROTATION_SCALE`).

    Targets are :class:`OrientationTarget` (rotation, world angular velocity and acceleration).
    """

    kind = "orientation"

    def __init__(self, robot: RobotModel, axes: str | None = None,
                 model: pin.Model | None = None, frame_id: int | None = None,
                 scale: float = ROTATION_SCALE) -> None:
        self._bind(robot, model, frame_id)
        _, rot = split_axes("xyz" if axes is None else axes, self.model.nv, rotation_only=True)
        self.angular = AngularPart(self.model.nv, rot)
        self.labels = tuple(ROTATION_LABELS[i] for i in rot)
        self.units = ("rad",) * len(self.labels)
        self.scale = float(scale)

    def evaluate(self, q: np.ndarray, v: np.ndarray, target: OrientationTarget) -> TaskState:
        jac6, placement = self._kinematics(q)
        e, edot, J, N, H, bias, omega = self.angular.terms(jac6, placement.rotation, v, target)
        return TaskState(e, edot, J, N, H, bias, placement.rotation.copy(), omega)

    def first_order(self, q: np.ndarray, v: np.ndarray, target: OrientationTarget
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        jac6, placement = self._kinematics(q)
        return self.angular.first_order(jac6, placement.rotation, v, target)[:3]

    def measure(self, q: np.ndarray) -> np.ndarray:
        """Frame rotation (world from frame), of shape (3, 3)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).rotation.copy()

    def hold(self, q: np.ndarray) -> OrientationTarget:
        return OrientationTarget.fixed(self.measure(q))

    def interpolate(self, start: OrientationTarget, end: OrientationTarget, s: float,
                    sd: float = 0.0, sdd: float = 0.0) -> OrientationTarget:
        """Geodesic ``R₀ exp(s φ)``, ``φ = log(R₀ᵀ R₁)``, ``ω = R₀ φ ṡ``, ``ω̇ = R₀ φ s̈``
        (:func:`~ocr.kinematics.tasks.so3.slerp`)."""
        return OrientationTarget(*slerp(start.rotation, end.rotation, s, sd, sdd))
