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

The fastest modes matter too: the PD is computed once per sample period T_s and held, and a
mode faster than about 2/T_s is unstable *as sampled* (:func:`sampled_radius`). The diagonal
default puts one where Λ is strongly oblique: on random-382 (three near-coplanar prismatic
joints) its fastest mode is 3.1/T_s at T_s = 1 ms, and every controller sharing it chatters at
its torque bounds (docs/comparison.md, "Held-out arms", random-382).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from ocr.control.base import task_jacobian
from ocr.control.gains import as_matrix
from ocr.kinematics.tasks import PositionTask, Task
from ocr.robots.model import RobotModel

__all__ = ["LoopModes", "SampledLoopWarning", "loop_modes", "sampled_radius",
           "stable_sample_time", "warn_sampled_loop"]

SAMPLED_TOLERANCE = 1e-6
"""ρ above 1 + this is unstable as sampled (ρ = 1 exactly: an undamped self-motion)."""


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
        kp: K_p per task axis [N/m, N m/rad], of shape (m,), or a matrix (m, m).
        kd: K_d per task axis [N s/m, N m s/rad], of shape (m,), or a matrix (m, m).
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
    stiffness, damping = as_matrix(kp, m), as_matrix(kd, m)
    minv_jt = np.linalg.solve(robot.mass_matrix(q), jac.T)
    inv_lambda = jac @ minv_jt
    # ω² are the eigenvalues of Λ⁻¹ K_p, real and >= 0: similar to K_p^½ Λ⁻¹ K_p^½
    root = _sqrt_psd(stiffness)
    scaled = root @ inv_lambda @ root
    stiff = np.linalg.eigvalsh(0.5 * (scaled + scaled.T))[0]
    if not stiff > 1e-12 * float(np.trace(scaled)):
        return LoopModes(np.zeros(2 * m, dtype=complex), 0.0, 0.0)
    if joint_damping is not None and np.any(joint_damping):
        bar = np.linalg.solve(inv_lambda, minv_jt.T)  # J̄ᵀ = Λ J M⁻¹, (m, n)
        damping = damping + bar @ (np.asarray(joint_damping, dtype=float)[:, None] * bar.T)
    system = np.block([[np.zeros((m, m)), np.eye(m)],
                       [-inv_lambda @ stiffness, -inv_lambda @ damping]])
    eigenvalues = np.linalg.eigvals(system)
    return LoopModes(eigenvalues, float(np.sqrt(stiff)), float(np.min(-eigenvalues.real)))


def _sqrt_psd(a: np.ndarray) -> np.ndarray:
    """The symmetric square root of a symmetric positive semi-definite matrix."""
    w, v = np.linalg.eigh(0.5 * (a + a.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


class SampledLoopWarning(UserWarning):
    """The Cartesian PD is unstable as sampled at this sample time (:func:`warn_sampled_loop`)."""


def _one_period(robot: RobotModel, kp: np.ndarray, kd: np.ndarray, sample_time: float,
                q: np.ndarray, joint_damping: np.ndarray | None, task: Task) -> np.ndarray:
    jac = task_jacobian(task, q)
    m, n = jac.shape
    stiff = jac.T @ as_matrix(kp, m) @ jac
    damp = jac.T @ as_matrix(kd, m) @ jac
    if joint_damping is not None:
        damp = damp + np.diag(np.broadcast_to(np.asarray(joint_damping, dtype=float), (n,)))
    mass = robot.mass_matrix(q)
    a_q, a_v = np.linalg.solve(mass, stiff), np.linalg.solve(mass, damp)
    t, eye = float(sample_time), np.eye(n)
    return np.block([[eye - 0.5 * t * t * a_q, t * eye - 0.5 * t * t * a_v],
                     [-t * a_q, eye - t * a_v]])


def sampled_radius(robot: RobotModel, kp: np.ndarray, kd: np.ndarray, sample_time: float,
                   q: np.ndarray | None = None, joint_damping: np.ndarray | None = None,
                   task: Task | None = None) -> float:
    """Spectral radius ρ of one sample period of the Cartesian PD, held over the period.

    Linearised at rest at q with gravity cancelled, M δq̈ = u_k with u_k = −Jᵀ(K_p J δq_k +
    K_d J δq̇_k) − B δq̇_k held over [t_k, t_k + T_s] (zero-order hold: exact for this double
    integrator), the state (δq, δq̇) advances by a 2n × 2n matrix; ρ > 1 means a disturbance
    grows by ρ per period, a chatter that only the torque bounds stop. A real mode at rate a
    is stable as sampled for a T_s < 2 (about). Not modelled: the integral term, the plant's
    friction, and the half-period delay of velocities differenced from encoder positions.

    Args:
        robot: The arm.
        kp: K_p per task axis, of shape (m,), or a matrix (m, m).
        kd: K_d per task axis, of shape (m,), or a matrix (m, m).
        sample_time: T_s [s].
        q: Posture, of shape (nq,); default the robot's home.
        joint_damping: B per joint [N m s/rad], of shape (n,), or None for none.
        task: The task (default the robot's position task).

    Returns:
        ρ: at most 1 + :data:`SAMPLED_TOLERANCE` for a loop that is stable as sampled (exactly
        1 along an undamped self-motion).
    """
    q = robot.q_home if q is None else np.asarray(q, dtype=float)
    task = task if task is not None else PositionTask(robot)
    period = _one_period(robot, kp, kd, sample_time, q, joint_damping, task)
    return float(np.max(np.abs(np.linalg.eigvals(period))))


def stable_sample_time(robot: RobotModel, kp: np.ndarray, kd: np.ndarray, sample_time: float,
                       q: np.ndarray | None = None, joint_damping: np.ndarray | None = None,
                       task: Task | None = None) -> float:
    """The largest T_s ≤ ``sample_time`` [s] at which :func:`sampled_radius` ≤ 1 (to 1 %)."""
    def stable(t: float) -> bool:
        return sampled_radius(robot, kp, kd, t, q, joint_damping, task) <= 1 + SAMPLED_TOLERANCE

    if stable(sample_time):
        return float(sample_time)
    low, high = float(sample_time), float(sample_time)
    while not stable(low) and low > 1e-9:
        high, low = low, low / 2
    while high - low > 0.01 * low:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if stable(mid) else (low, mid)
    return low


def warn_sampled_loop(robot: RobotModel, name: str, kp: np.ndarray, kd: np.ndarray,
                      sample_time: float, q: np.ndarray, joint_damping: np.ndarray | None = None,
                      task: Task | None = None) -> float:
    """Warn (:class:`SampledLoopWarning`) when controller ``name``'s Cartesian PD is unstable
    as sampled at q (:func:`sampled_radius`); the run goes on. Returns ρ."""
    rho = sampled_radius(robot, kp, kd, sample_time, q, joint_damping, task)
    if rho > 1 + SAMPLED_TOLERANCE:
        t_ok = stable_sample_time(robot, kp, kd, sample_time, q, joint_damping, task)
        warnings.warn(
            f"controller {name!r}: its Cartesian PD is unstable as sampled at T_s = "
            f"{1e3 * sample_time:.3g} ms on this arm at the start (a disturbance grows "
            f"{rho:.3g}x per period), so it will chatter at the torque bounds; lower kp and kd, "
            f"set pd_shape = \"full\" (K from the task inertia matrix), or the sample time to "
            f"{1e3 * t_ok:.2g} ms or less", SampledLoopWarning,
            stacklevel=2)
    return rho
