"""Default gains for an arm that comes without any: scaled by its task-space inertia at home.

The Cartesian PID is tuned per axis as a mass-spring-damper: with Λ = (J M⁻¹ Jᵀ)⁻¹ the
task-space inertia at the home configuration (a gain-design quantity, computed once; the
controller itself never inverts a Jacobian), K_p = Λ_ii ω², K_d = 2 ζ Λ_ii ω, K_i = K_p / T_i.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.control.gains import OptimalGains, PIDGains
from ocr.kinematics import TaskKinematics
from ocr.robots.model import RobotModel

__all__ = ["default_joint_damping", "default_optimal_gains", "default_pid_gains", "task_inertia"]


def task_inertia(robot: RobotModel, q: np.ndarray | None = None) -> np.ndarray:
    """Diagonal of the task-space inertia Λ [kg] at q (default home), of shape (m,)."""
    q = robot.q_home if q is None else q
    data = robot.model.createData()
    mass = pin.crba(robot.model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    jac = TaskKinematics(robot).jacobian(q)
    inv_lambda = jac @ np.linalg.solve(mass, jac.T)
    lam = np.linalg.inv(inv_lambda + 1e-9 * np.eye(robot.m))
    return np.clip(np.diag(lam), 1e-3, None)


def default_pid_gains(robot: RobotModel, bandwidth: float = 25.0, damping: float = 1.0,
                      integral_time: float = 1.0) -> PIDGains:
    """PID gains giving each task axis a natural frequency ``bandwidth`` [rad/s].

    The integral gain is K_p / integral_time [1/s], which removes the gravity sag of an arm
    without gravity compensation in about ``integral_time`` seconds.
    """
    lam = task_inertia(robot)
    kp = lam * bandwidth**2
    return PIDGains.create(robot.m, kp, 2.0 * damping * lam * bandwidth, kp / integral_time)


def default_optimal_gains(robot: RobotModel, gamma: float = 0.1) -> OptimalGains:
    """Optimal-part gains in the spirit of Table 4: K_o = α = 10 per axis, γ per joint.

    γ_i = gamma · M_ii(q_home) / (0.05 kg m²): the sensitivities scale like M⁻¹, so scaling
    the step by the joint's inertia gives light wrist joints and heavy shoulders comparable
    steps (0.05 kg m² is the paper arm's shoulder inertia at its home).
    """
    mass = pin.crba(robot.model, robot.model.createData(), robot.q_home)
    return OptimalGains.create(robot.m, robot.nv, 10.0, 10.0,
                               gamma * np.diag(mass) / 0.05)


def default_joint_damping(robot: RobotModel, rate: float = 10.0) -> np.ndarray:
    """Joint damping B_i = 2 rate / (M⁻¹(q_home))_ii [N m s/rad], of shape (n,).

    ``1 / (M⁻¹)_ii`` is the inertia joint i feels when the other joints are free, so each
    joint's own velocity decays at about ``2 rate`` [1/s] whatever the chain. (Scaling by
    diag(M) instead over-damps the proximal joints of long chains, whose diag(M) includes the
    whole distal chain, and the sampled loop then goes unstable: a 5-link planar arm already
    oscillates.) Zero on arms with as many joints as task axes, where the Cartesian PD damps
    every direction.
    """
    if robot.nv == robot.m:
        return np.zeros(robot.nv)
    mass = pin.crba(robot.model, robot.model.createData(), robot.q_home)
    mass = np.triu(mass) + np.triu(mass, 1).T
    return 2.0 * rate / np.diag(np.linalg.inv(mass))
