"""Cross-check of the two plant engines: MuJoCo against Pinocchio at random states.

MuJoCo compiles the robot's URDF by its own parser (:mod:`ocr.sim.mujoco_model`), so equal
mass matrices, bias forces and accelerations mean both engines read the same kinematics and
inertias and compute the same rigid-body dynamics. Limits, damping and contacts are off for the
check: they are the models' deliberate differences, not errors.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.checks.kinematics import Check
from ocr.robots.model import RobotModel
from ocr.sim.mujoco_model import build_mujoco_model, import_mujoco, mujoco_available

__all__ = ["EngineComparison", "compare_engines", "mujoco_available", "verify_engines"]


class EngineComparison(NamedTuple):
    """Worst discrepancies between MuJoCo and Pinocchio over the sampled states.

    Each error is the largest absolute difference of a state divided by the largest entry of
    Pinocchio's value at that state (worst state kept).
    """

    robot: str
    """Robot name."""
    states: int
    """Number of random states (q, v, τ)."""
    mass_matrix: float
    """Relative error of M(q) (Pinocchio: CRBA; MuJoCo: ``mj_fullM``)."""
    bias: float
    """Relative error of C(q, v) v + g(q) (``nonLinearEffects``; ``qfrc_bias``)."""
    forward_dynamics: float
    """Relative error of q̈ = M⁻¹(τ - bias) (ABA; ``mj_forward``'s ``qacc``)."""
    abs_errors: tuple[float, float, float]
    """Largest absolute errors of M [kg m²], bias [N m] and q̈ [rad/s²]."""
    tolerance: float
    """Relative tolerance."""

    @property
    def ok(self) -> bool:
        """Whether every quantity is within the tolerance."""
        return all(np.isfinite(e) and e <= self.tolerance
                   for e in (self.mass_matrix, self.bias, self.forward_dynamics))

    def checks(self) -> list[Check]:
        """The comparison as ``ocr verify`` rows."""
        labels = ("MuJoCo vs Pinocchio: M(q)", "MuJoCo vs Pinocchio: bias C(q,v)v + g(q)",
                  "MuJoCo vs Pinocchio: forward dynamics")
        rel = (self.mass_matrix, self.bias, self.forward_dynamics)
        return [Check(label, a, r, self.tolerance)
                for label, a, r in zip(labels, self.abs_errors, rel, strict=True)]


def _errors(value: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    err = float(np.max(np.abs(value - reference)))
    return err, err / max(float(np.max(np.abs(reference))), 1e-300)


def compare_engines(robot: RobotModel, *, states: int = 10, seed: int = 0,
                    spread: float = np.pi, speed: float = 2.0, torque: float = 5.0,
                    tolerance: float = 1e-9) -> EngineComparison:
    """Compare MuJoCo's and Pinocchio's dynamics of a robot at random states.

    Args:
        robot: The robot (MuJoCo reads its URDF text; Pinocchio is ``robot.model``).
        states: Number of random states.
        seed: Seed of the states.
        spread: Configurations ``q_home ⊕ u``, u uniform in ±spread [rad].
        speed: Joint velocities uniform in ±speed [rad/s].
        torque: Torques uniform in ±torque [N m].
        tolerance: Relative tolerance of the verdict.

    Returns:
        The worst relative and absolute errors.

    Raises:
        ConfigError: MuJoCo is not installed.
        URDFError: MuJoCo cannot compile the URDF.
    """
    mujoco = import_mujoco()
    mj_model, smap = build_mujoco_model(robot, joint_limits=False)
    mj_data = mujoco.MjData(mj_model)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    worst = np.zeros((3, 2))
    full = np.zeros((mj_model.nv, mj_model.nv))
    for _ in range(states):
        q = robot.random_configuration(rng, spread)
        v = rng.uniform(-speed, speed, robot.nv)
        tau = rng.uniform(-torque, torque, robot.nv)
        mj_data.qpos[:], mj_data.qvel[:] = smap.to_mujoco(q, v)
        mj_data.qfrc_applied[:] = smap.torque_to_mujoco(tau)
        mujoco.mj_forward(mj_model, mj_data)
        mujoco.mj_fullM(mj_model, mj_data, full)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        bias, acc = np.empty(robot.nv), np.empty(robot.nv)
        bias[smap.pin_v] = mj_data.qfrc_bias[smap.mj_v]
        acc[smap.pin_v] = mj_data.qacc[smap.mj_v]
        pairs = ((smap.matrix_from_mujoco(full), mass),
                 (bias, pin.nonLinearEffects(model, data, q, v)),
                 (acc, pin.aba(model, data, q, v, tau)))
        for row, (mine, ref) in enumerate(pairs):
            worst[row] = np.maximum(worst[row], _errors(mine, ref))
    return EngineComparison(robot.name, int(states), float(worst[0, 1]), float(worst[1, 1]),
                            float(worst[2, 1]), (float(worst[0, 0]), float(worst[1, 0]),
                                                    float(worst[2, 0])),
                            float(tolerance))


def verify_engines(robot: RobotModel, seed: int = 0, tolerance: float = 1e-9) -> list[Check]:
    """``ocr verify`` rows: MuJoCo's M, bias and forward dynamics against Pinocchio's.

    Raises:
        ConfigError: MuJoCo is not installed (callers that treat it as optional check
            :func:`mujoco_available` first).
    """
    return compare_engines(robot, seed=seed, tolerance=tolerance).checks()
