"""Operational-space control (Khatib): task-space computed torque on the controller's model.

At each sample, from the measured (q, v), on the controller's own model:

- ``M = crba(q)`` (symmetrised), its Cholesky factor ``M = L Lᵀ`` and ``Y = L⁻¹ Jᵀ``, so that
  ``Λ⁻¹ = J M⁻¹ Jᵀ = Yᵀ Y`` and ``M⁻¹ Jᵀ = L⁻ᵀ Y`` come without an explicit inverse;
- the task inertia ``Λ = U diag(μ / (μ² + ε²)) Uᵀ`` from the eigen-decomposition
  ``Λ⁻¹ = U diag(μ) Uᵀ``: equal to ``(Λ⁻¹)⁻¹`` when every μ ≫ ε, and bounded by ``1/(2ε)``
  (going to zero along the lost direction) at a singular configuration;
- ``F = Λ (ẍ_d + K_d ė + K_p e - J̇ q̇)`` with ``J̇ q̇ = N q̇`` (the task's bias b);
- ``τ = sat(Jᵀ F + C q̇ + g + (I - Jᵀ J̄ᵀ)(k_p,null (q_home ⊖ q) - k_d,null q̇))`` with the
  dynamically consistent inverse ``J̄ = M⁻¹ Jᵀ Λ``.

The controller has no internal state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.control.base import (
    AnyTarget,
    Controller,
    ControlSignals,
    check_finite,
    check_gain_sizes,
    check_posture,
)
from ocr.control.constants import SAMPLE_TIME
from ocr.control.gains import as_vector
from ocr.exceptions import RobotError
from ocr.kinematics.tasks import Task
from ocr.robots.model import RobotModel

__all__ = ["OSCGains", "OperationalSpaceController", "regularised_task_inertia"]


@dataclass(frozen=True)
class OSCGains:
    """Gains of the operational-space controller.

    Attributes:
        kp: Task stiffness per axis [1/s^2], of shape (m,), positive.
        kd: Task damping per axis [1/s], of shape (m,), non-negative.
        null_kp: Null-space posture stiffness [N m/rad], of shape (n,), non-negative.
        null_kd: Null-space joint damping [N m s/rad], of shape (n,), non-negative.
        regularisation: ε of the task inertia [1/kg] (the units of ``J M⁻¹ Jᵀ``), positive.
    """

    kp: np.ndarray
    kd: np.ndarray
    null_kp: np.ndarray
    null_kd: np.ndarray
    regularisation: float

    @classmethod
    def create(cls, m: int, n: int, kp: ArrayLike = 400.0, kd: ArrayLike = 40.0,
               null_kp: ArrayLike = 0.0, null_kd: ArrayLike = 0.0,
               regularisation: float = 1e-3) -> OSCGains:
        """Validated gains for an m-axis task on an n-joint arm (scalars broadcast)."""
        return cls(as_vector(kp, m, "kp", sign="positive"),
                   as_vector(kd, m, "kd", sign="nonnegative"),
                   as_vector(null_kp, n, "null_kp", sign="nonnegative"),
                   as_vector(null_kd, n, "null_kd", sign="nonnegative"),
                   float(as_vector(regularisation, 1, "regularisation", sign="positive")[0]))

    @classmethod
    def from_bandwidth(cls, robot: RobotModel, bandwidth: float = 25.0,
                       damping_ratio: float = 1.0, null_bandwidth: float = 5.0,
                       regularisation: float = 1e-3, q: np.ndarray | None = None,
                       task: Task | None = None) -> OSCGains:
        """Task gains ``K_p = ω²``, ``K_d = 2 ζ ω``; null-space gains scaled by the inertia at
        home, ``k_p,null = ω_n² M_ii``, ``k_d,null = 2 ζ ω_n M_ii``.

        Args:
            robot: The arm; the diagonal of M(q_home) [kg m^2] sets the joint scales.
            bandwidth: Task natural frequency ω [rad/s], positive.
            damping_ratio: ζ of the task and null-space loops, non-negative.
            null_bandwidth: Null-space natural frequency ω_n [rad/s], non-negative.
            regularisation: As in :meth:`create`.
            q: Posture at which M is taken, of shape (nq,); default home.
            task: The task whose axes the gains are for (default the robot's position task).
        """
        w = float(as_vector(bandwidth, 1, "bandwidth", sign="positive")[0])
        zeta = float(as_vector(damping_ratio, 1, "damping_ratio", sign="nonnegative")[0])
        wn = float(as_vector(null_bandwidth, 1, "null_bandwidth", sign="nonnegative")[0])
        diag = np.diag(robot.mass_matrix(q)).copy()
        m = robot.m if task is None else task.m
        return cls.create(m, robot.nv, w * w, 2.0 * zeta * w, wn * wn * diag,
                          2.0 * zeta * wn * diag, regularisation)

    @property
    def m(self) -> int:
        """Number of task axes."""
        return self.kp.shape[0]

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.null_kp.shape[0]


def regularised_task_inertia(lambda_inv: np.ndarray, eps: float) -> np.ndarray:
    """``U diag(μ / (μ² + ε²)) Uᵀ`` for the symmetric ``Λ⁻¹ = U diag(μ) Uᵀ`` [kg], (m, m)."""
    mu, u = np.linalg.eigh(0.5 * (lambda_inv + lambda_inv.T))
    mu = np.maximum(mu, 0.0)
    return (u * (mu / (mu * mu + eps * eps))) @ u.T


class OperationalSpaceController(Controller):
    """Task-space inverse dynamics with a dynamically consistent null-space posture torque.

    Args:
        robot: The arm and its task.
        gains: Task and null-space gains for the robot's m axes and n joints.
        sample_time: Control period T_s [s].
        torque_limit: Per-joint bound [N m] (scalar or (n,)); default the model's effort limits.
        model: The controller's own Pinocchio model (default ``robot.model``).
        q_home: Posture of the null-space term, of shape (nq,); default ``robot.q_home``.
        name: Name in logs and tables (default ``"osc"``).
    """

    name = "osc"

    def __init__(self, robot: RobotModel, gains: OSCGains, sample_time: float = SAMPLE_TIME,
                 torque_limit: ArrayLike | None = None, model: pin.Model | None = None,
                 q_home: np.ndarray | None = None, name: str | None = None,
                 task: Task | None = None) -> None:
        super().__init__(robot, sample_time, torque_limit, model, name, task)
        check_gain_sizes("OSC", gains, robot, self.task)
        self.gains = gains
        self.data = self.model.createData()
        self.q_home = check_posture(q_home, robot, self.model)
        self.reset()

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        self._signals = None

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) [kg m^2], symmetric, of shape (n, n)."""
        upper = np.triu(pin.crba(self.model, self.data, q))
        return upper + np.triu(upper, 1).T

    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: AnyTarget) -> np.ndarray:
        g = self.gains
        state = self.task.evaluate(q, v, target)
        J, e, edot = state.J, state.e, state.edot
        try:
            chol = np.linalg.cholesky(self.mass_matrix(q))
        except np.linalg.LinAlgError:
            raise RobotError(f"{self.robot.name}: the joint inertia matrix is not positive "
                             f"definite at t = {t:.4f} s; give every moving link a mass and "
                             "an inertia") from None
        y = np.linalg.solve(chol, J.T)  # L⁻¹ Jᵀ, (n, m)
        minv_jt = np.linalg.solve(chol.T, y)  # M⁻¹ Jᵀ, (n, m)
        lam = regularised_task_inertia(y.T @ y, g.regularisation)
        force = lam @ (state.bias + g.kd * edot + g.kp * e)  # bias: ẍ_d − N v for position
        tau_fb = J.T @ force + pin.nonLinearEffects(self.model, self.data, q, v)
        if np.any(g.null_kp) or np.any(g.null_kd):
            tau0 = g.null_kp * pin.difference(self.model, q, self.q_home) - g.null_kd * v
            jbar_t = lam @ minv_jt.T  # J̄ᵀ = Λ J M⁻¹, (m, n)
            tau_fb = tau_fb + tau0 - J.T @ (jbar_t @ tau0)
        saturated = np.abs(tau_fb) >= self.tau_max
        tau = np.clip(tau_fb, -self.tau_max, self.tau_max)
        check_finite(t, tau=tau)
        self._signals = ControlSignals(e, edot, force, tau_fb, np.zeros(self.n), tau,
                                       saturated, 0.0)
        return tau
