"""The modes of the stabilising part: how fast the Cartesian PD settles the task at a posture.

Linearised about a posture at rest with gravity cancelled, the PD τ = Jᵀ(K_p e + K_d ė) − B q̇
gives, on the task coordinates x = J δq,

    Λ ẍ + (K_d + J̄ᵀ B J̄) ẋ + K_p x = 0,   Λ = (J M⁻¹ Jᵀ)⁻¹,  J̄ = M⁻¹ Jᵀ Λ,

exact for B = 0 (the joint-space modes of M δq̈ = −Jᵀ(K_p J δq + K_d J δq̇) are these m pairs
plus the undriven self-motion) and the dynamically consistent share of B otherwise. The default
K_p = 25² diag(Λ(q0)), K_d = 2·25 diag(Λ(q0)) gives 25 rad/s and critical damping along axes
where Λ is diagonal; where Λ's principal axes are oblique, or where the defaults cap Λ_ii, a
mode is slower, with K_d/K_p = 2/25 leaving it the damping ratio ω/25: a 5 rad/s mode decays at
only 1/s. The Gauss-Newton step, which removes w on its time constant T_c through this loop,
then outruns it (docs/method.md, "The time constant against the stabilising part's
slowest mode").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ocr.control.base import task_jacobian
from ocr.kinematics.tasks import PositionTask, Task
from ocr.robots.model import RobotModel

__all__ = ["LoopModes", "loop_modes"]


class LoopModes(NamedTuple):
    """The task modes of the Cartesian PD at one posture."""

    eigenvalues: np.ndarray
    """The 2m eigenvalues λ [1/s] of the linearised task loop, of shape (2m,), complex."""
    frequency: float
    """Slowest undamped natural frequency ω_min [rad/s]: √ of the smallest eigenvalue of
    K_p^½ J M⁻¹ Jᵀ K_p^½."""
    decay: float
    """Slowest decay rate σ_min = min −Re λ [1/s]: the loop settles on the time scale 1/σ_min."""


def loop_modes(robot: RobotModel, kp: np.ndarray, kd: np.ndarray, q: np.ndarray | None = None,
               joint_damping: np.ndarray | None = None, task: Task | None = None) -> LoopModes:
    """The linearised task modes of the Cartesian PD (with joint damping B) at rest at q.

    Args:
        robot: The arm.
        kp: K_p per task axis [N/m, N m/rad], of shape (m,).
        kd: K_d per task axis [N s/m, N m s/rad], of shape (m,).
        q: Posture, of shape (nq,); default the robot's home.
        joint_damping: B per joint [N m s/rad], of shape (n,), or None for none.
        task: The task (default the robot's position task).

    Returns:
        The eigenvalues, ω_min and σ_min; ω_min = σ_min = 0 at a singular posture.
    """
    q = robot.q_home if q is None else np.asarray(q, dtype=float)
    task = task if task is not None else PositionTask(robot)
    jac = task_jacobian(task, q)
    m = jac.shape[0]
    kp = np.broadcast_to(np.asarray(kp, dtype=float).reshape(-1), (m,))
    kd = np.broadcast_to(np.asarray(kd, dtype=float).reshape(-1), (m,))
    minv_jt = np.linalg.solve(robot.mass_matrix(q), jac.T)
    inv_lambda = jac @ minv_jt
    root = np.sqrt(kp)
    stiff = np.linalg.eigvalsh(root[:, None] * inv_lambda * root[None, :])[0]
    if not stiff > 1e-12 * float(np.trace(root[:, None] * inv_lambda * root[None, :])):
        return LoopModes(np.zeros(2 * m, dtype=complex), 0.0, 0.0)
    damping = np.diag(kd)
    if joint_damping is not None and np.any(joint_damping):
        bar = np.linalg.solve(inv_lambda, minv_jt.T)  # J̄ᵀ = Λ J M⁻¹, (m, n)
        damping = damping + bar @ (np.asarray(joint_damping, dtype=float)[:, None] * bar.T)
    system = np.block([[np.zeros((m, m)), np.eye(m)],
                       [-inv_lambda * kp[None, :], -inv_lambda @ damping]])
    eigenvalues = np.linalg.eigvals(system)
    return LoopModes(eigenvalues, float(np.sqrt(stiff)), float(np.min(-eigenvalues.real)))
