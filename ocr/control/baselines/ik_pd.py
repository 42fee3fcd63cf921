"""Differential inverse kinematics plus joint-space PD: the pipeline the paper does without.

At each sample k, on the controller's own model:

1. closed-loop IK (damped least squares) on the task at the joint reference q_r:
   ``q̇_r = J⁺_λ (∂e/∂t + K_ik e(q_r)) + (I - J⁺ J) k_null (q_home ⊖ q_r)`` (a position task:
   ``J⁺_λ (ẋ_d + K_ik (x_d - x(q_r)))``), with
   ``J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹`` computed from the SVD of J(q_r), and ``I - J⁺ J`` the exact
   projector on the null space of J (singular values below ``rcond · σ_max`` count as zero);
2. joint PD with gravity compensation at the measured (q, v):
   ``τ = sat(K_p (q_r ⊖ q) + K_d (q̇_r - v) + g(q))``;
3. ``q_r ← q_r ⊕ T_s q̇_r`` (``pinocchio.integrate``), so the reference never leaves the
   configuration manifold (continuous joints included).

q_r starts at the configuration given to :meth:`reset` or, failing that, at the first measured q.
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
    task_on_model,
)
from ocr.control.constants import SAMPLE_TIME
from ocr.control.gains import as_vector
from ocr.kinematics.tasks import Task
from ocr.robots.model import RobotModel

__all__ = ["DifferentialIKPD", "IKPDGains", "dls_and_null_projector"]


@dataclass(frozen=True)
class IKPDGains:
    """Gains of the differential-IK + joint-PD baseline.

    Attributes:
        ik_gain: Closed-loop IK gain K_ik per task axis [1/s], of shape (m,), positive.
        damping: Damping λ of the least squares [m], >= 0 (0: plain pseudo-inverse).
        kp: Joint stiffness K_p [N m/rad], of shape (n,), positive.
        kd: Joint damping K_d [N m s/rad], of shape (n,), non-negative.
        null_gain: Null-space posture gain k_null [1/s], of shape (n,), non-negative.
    """

    ik_gain: np.ndarray
    damping: float
    kp: np.ndarray
    kd: np.ndarray
    null_gain: np.ndarray

    @classmethod
    def create(cls, m: int, n: int, kp: ArrayLike, kd: ArrayLike, ik_gain: ArrayLike = 20.0,
               damping: float = 0.01, null_gain: ArrayLike = 1.0) -> IKPDGains:
        """Validated gains for an m-axis task on an n-joint arm (scalars broadcast)."""
        return cls(as_vector(ik_gain, m, "ik_gain", sign="positive"),
                   float(as_vector(damping, 1, "damping", sign="nonnegative")[0]),
                   as_vector(kp, n, "kp", sign="positive"),
                   as_vector(kd, n, "kd", sign="nonnegative"),
                   as_vector(null_gain, n, "null_gain", sign="nonnegative"))

    @classmethod
    def from_bandwidth(cls, robot: RobotModel, bandwidth: float = 30.0, damping_ratio: float = 1.0,
                       ik_gain: ArrayLike = 20.0, damping: float = 0.01,
                       null_gain: ArrayLike | None = None, q: np.ndarray | None = None,
                       task: Task | None = None) -> IKPDGains:
        """Joint gains scaled by the inertia at home: ``K_p = ω² M_ii``, ``K_d = 2 ζ ω M_ii``.

        Args:
            robot: The arm; the diagonal of M(q) [kg m^2] sets the joint scales.
            bandwidth: Joint natural frequency ω [rad/s], positive.
            damping_ratio: ζ, non-negative.
            ik_gain, damping: As in :meth:`create`.
            null_gain: As in :meth:`create`; default 1 on a redundant arm (n > m), else 0.
            q: Posture at which M is taken, of shape (nq,); default home.
            task: The task whose axes the gains are for (default the robot's position task).
        """
        w = float(as_vector(bandwidth, 1, "bandwidth", sign="positive")[0])
        zeta = float(as_vector(damping_ratio, 1, "damping_ratio", sign="nonnegative")[0])
        diag = np.diag(robot.mass_matrix(q)).copy()
        m = robot.m if task is None else task.m
        if null_gain is None:
            null_gain = 1.0 if robot.nv > m else 0.0
        return cls.create(m, robot.nv, w * w * diag, 2.0 * zeta * w * diag, ik_gain,
                          damping, null_gain)

    @property
    def m(self) -> int:
        """Number of task axes."""
        return self.ik_gain.shape[0]

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.kp.shape[0]


def dls_and_null_projector(J: np.ndarray, damping: float, rcond: float = 1e-8
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Damped least-squares inverse and null-space projector from one SVD.

    Args:
        J: Jacobian, of shape (m, n).
        damping: λ [m] (units of J's entries times rad).
        rcond: Singular values below ``rcond · σ_max`` are treated as zero.

    Returns:
        ``Jᵀ (J Jᵀ + λ² I)⁻¹`` of shape (n, m), and ``I - J⁺ J`` of shape (n, n).
    """
    u, s, vt = np.linalg.svd(J, full_matrices=False)
    tol = rcond * (s[0] if s.size else 0.0)
    rank = s > tol
    inv = np.where(rank, s / np.maximum(s * s + damping * damping, 1e-300), 0.0)
    dls = (vt.T * inv) @ u.T
    v_r = vt[rank]
    return dls, np.eye(J.shape[1]) - v_r.T @ v_r


class DifferentialIKPD(Controller):
    """Closed-loop differential IK (damped least squares) feeding a joint PD + g(q).

    Its signals carry ``force = 0`` (no Cartesian force is formed) and ``tau_task`` = the
    unsaturated joint PD + gravity torque.

    Args:
        robot: The arm and its task.
        gains: IK and joint PD gains for the robot's m axes and n joints.
        sample_time: Control period T_s [s].
        torque_limit: Per-joint bound [N m] (scalar or (n,)); default the model's effort limits.
        model: The controller's own Pinocchio model (default ``robot.model``).
        q_home: Posture the null-space term pulls the reference toward, of shape (nq,);
            default ``robot.q_home``.
        name: Name in logs and tables (default the type's).
    """

    name = "ik+pd"

    def __init__(self, robot: RobotModel, gains: IKPDGains, sample_time: float = SAMPLE_TIME,
                 torque_limit: ArrayLike | None = None, model: pin.Model | None = None,
                 q_home: np.ndarray | None = None, name: str | None = None,
                 task: Task | None = None) -> None:
        super().__init__(robot, sample_time, torque_limit, model, name, task)
        check_gain_sizes("IK+PD", gains, robot, self.task)
        self.gains = gains
        self._ref_task = task_on_model(self.task, robot, self.model, fresh=True)  # for q_r
        self._rest = np.zeros(self.n)
        self.q_home = check_posture(q_home, robot, self.model)
        self.reset()

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        self._q_r = None if q is None else np.array(q, dtype=float)
        self._q_ref = self._q_r
        self._qd_ref = np.zeros(self.n)
        self._signals = None

    @property
    def q_ref(self) -> np.ndarray | None:
        """Joint reference q_r used by the last step, of shape (nq,).

        Before the first step: the configuration given to :meth:`reset`, or None.
        """
        return None if self._q_ref is None else self._q_ref.copy()

    @property
    def qd_ref(self) -> np.ndarray:
        """Joint reference velocity q̇_r of the last step [rad/s], of shape (n,)."""
        return self._qd_ref.copy()

    def reference_velocity(self, q_r: np.ndarray, target: AnyTarget) -> np.ndarray:
        """CLIK velocity q̇_r [rad/s] of shape (n,) at the reference q_r for ``target``."""
        g = self.gains
        # At rest at q_r: e(q_r) and ė = ∂e/∂t (a position task's x_d − x(q_r) and ẋ_d).
        e_r, feed, jac = self._ref_task.first_order(q_r, self._rest, target)
        dls, null = dls_and_null_projector(jac, g.damping)
        qd = dls @ (feed + g.ik_gain * e_r)
        if np.any(g.null_gain):
            qd = qd + null @ (g.null_gain * pin.difference(self.model, q_r, self.q_home))
        return qd

    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: AnyTarget) -> np.ndarray:
        if self._q_r is None:
            self._q_r = np.array(q, dtype=float)
        q_r = self._q_r
        qd_r = self.reference_velocity(q_r, target)
        g = self.gains
        e, edot, _ = self.task.first_order(q, v, target)
        tau_fb = (g.kp * pin.difference(self.model, q, q_r) + g.kd * (qd_r - v)
                  + pin.computeGeneralizedGravity(self.model, self.task.data, q))
        saturated = np.abs(tau_fb) >= self.tau_max
        tau = np.clip(tau_fb, -self.tau_max, self.tau_max)
        check_finite(t, tau=tau, q_ref=q_r)
        self._signals = ControlSignals(e, edot, np.zeros(self.m), tau_fb, np.zeros(self.n), tau,
                                       saturated, 0.0)
        self._q_ref, self._qd_ref = q_r, qd_r
        self._q_r = pin.integrate(self.model, q_r, self.sample_time * qd_r)
        return tau
