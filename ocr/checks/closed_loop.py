"""Closed-loop check of the controller's sensitivities and gradient by finite differences.

With γ = 0 and τ_o frozen at ±h along each joint, the central difference of the simulated
closed-loop q(t), q̇(t) must equal the controller's S_q(t), S_v(t), and the difference of the
cost I(t) its gradient ∂I/∂τ_o. Used by ``ocr verify`` and by the tests.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.checks.kinematics import Check
from ocr.control import OnlineOptimalController, OptimalGains, PIDGains, Target
from ocr.control.defaults import default_joint_damping, default_pid_gains
from ocr.kinematics import TaskKinematics
from ocr.robots.model import RobotModel
from ocr.sim.plant import Plant
from ocr.sim.simulate import simulate

__all__ = ["SensitivityComparison", "compare_sensitivities", "verify_closed_loop"]


class SensitivityComparison(NamedTuple):
    """Analytic and finite-difference closed-loop derivatives at the end of a run."""

    s_q: np.ndarray
    """Controller's S_q = ∂q/∂τ_o, of shape (n, n)."""
    s_v: np.ndarray
    """Controller's S_v = ∂q̇/∂τ_o, of shape (n, n)."""
    gradient: np.ndarray
    """Controller's ∂I/∂τ_o, of shape (n,)."""
    fd_s_q: np.ndarray
    """Central difference of q(T) (via pinocchio.difference), of shape (n, n)."""
    fd_s_v: np.ndarray
    """Central difference of q̇(T), of shape (n, n)."""
    fd_gradient: np.ndarray
    """Central difference of I(T), of shape (n,)."""
    saturated_fraction: float
    """Fraction of samples with a saturated joint in the nominal run."""


def _wiggle(robot: RobotModel, amplitude: float, omega: float = 2.0):
    x0 = TaskKinematics(robot).position(robot.q_home)
    direction = np.ones(robot.m) / np.sqrt(robot.m)

    def trajectory(t: float) -> Target:
        return Target(x0 + amplitude * np.sin(omega * t) * direction,
                      amplitude * omega * np.cos(omega * t) * direction)

    return trajectory


def compare_sensitivities(
    robot: RobotModel, *, pid: PIDGains | None = None, optimal: OptimalGains | None = None,
    duration: float = 0.5, torque_limit: ArrayLike | None = None, q0: np.ndarray | None = None,
    amplitude: float = 0.03, h: float = 1e-5, sensitivity: str = "closed-loop",
    scheme: str = "rk4", substeps: int = 1, plant_substeps: int = 1,
    joint_damping: ArrayLike | None = None,
) -> SensitivityComparison:
    """Run the frozen closed loop nominally and at τ_o = ±h e_j; compare at the last sample."""
    pid = pid or default_pid_gains(robot)
    optimal = optimal or OptimalGains.create(robot.m, robot.nv, 1.0, 5.0, 0.0)
    kin = TaskKinematics(robot)
    trajectory = _wiggle(robot, amplitude)
    q0 = robot.q_home if q0 is None else q0
    damping = default_joint_damping(robot) if joint_damping is None else joint_damping

    def run(tau_o0):
        ctrl = OnlineOptimalController(robot, pid, optimal, torque_limit=torque_limit,
                                       sensitivity=sensitivity, scheme=scheme,
                                       substeps=substeps, freeze=True, tau_o0=tau_o0,
                                       joint_damping=damping)
        res = simulate(Plant(robot.model, substeps=plant_substeps), ctrl, trajectory,
                       duration, q0, task_position=kin.position)
        return res, ctrl

    nominal, ctrl = run(np.zeros(robot.nv))
    s_q, s_v, _ = ctrl.sample_sensitivities
    n = robot.nv
    fd_q, fd_v, fd_g = np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
    for j in range(n):
        delta = np.zeros(n)
        delta[j] = h
        plus, _ = run(delta)
        minus, _ = run(-delta)
        fd_q[:, j] = pin.difference(robot.model, minus.q[-1], plus.q[-1]) / (2 * h)
        fd_v[:, j] = (plus.v[-1] - minus.v[-1]) / (2 * h)
        fd_g[j] = (plus.cost[-1] - minus.cost[-1]) / (2 * h)
    return SensitivityComparison(s_q, s_v, ctrl.gradient.copy(), fd_q, fd_v, fd_g,
                                 float(nominal.saturated.any(axis=1).mean()))


def verify_closed_loop(robot: RobotModel, seed: int = 0, tolerance: float = 1e-5
                       ) -> list[Check]:
    """``ocr verify`` rows: S_q, S_v and ∂I/∂τ_o against the closed-loop finite differences."""
    del seed  # the check is deterministic
    cmp = compare_sensitivities(robot)
    rows = []
    for label, mine, ref in (("closed-loop S_q = dq/dtau_o", cmp.s_q, cmp.fd_s_q),
                             ("closed-loop S_v = dqdot/dtau_o", cmp.s_v, cmp.fd_s_v),
                             ("gradient dI/dtau_o", cmp.gradient, cmp.fd_gradient)):
        abs_err = float(np.max(np.abs(mine - ref)))
        rel = abs_err / max(float(np.max(np.abs(ref))), 1e-12)
        rows.append(Check(label, abs_err, rel, tolerance))
    return rows


