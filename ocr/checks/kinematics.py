"""Check every analytical task derivative against central finite differences.

Used by ``ocr verify`` on arms users bring; the tests use the same references.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ocr.checks.finite_diff import fd_derivative, fd_task_derivatives
from ocr.kinematics.task import TaskKinematics
from ocr.robots.model import RobotModel

__all__ = ["Check", "relative_error", "verify_kinematics"]


class Check(NamedTuple):
    """The worst discrepancy of one analytical quantity over the sampled states."""

    quantity: str
    """What was checked, e.g. ``"N = d(J qdot)/dq"``."""
    abs_error: float
    """Largest absolute difference to the finite-difference reference."""
    rel_error: float
    """Largest difference relative to the reference's largest entry."""
    tolerance: float
    """Relative tolerance the check must meet."""

    @property
    def ok(self) -> bool:
        """Whether the check passed."""
        return bool(np.isfinite(self.rel_error) and self.rel_error <= self.tolerance)


def relative_error(value: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Absolute and relative (to the reference's max-norm, floored at 1) max discrepancy."""
    err = float(np.max(np.abs(np.asarray(value) - np.asarray(reference)), initial=0.0))
    return err, err / max(1.0, float(np.max(np.abs(reference), initial=0.0)))


def verify_kinematics(
    robot: RobotModel, samples: int = 5, seed: int = 0, tolerance: float = 1e-6
) -> list[Check]:
    """Compare J, N, ∂(JᵀF)/∂q, ∂g/∂q and the null-space torque's ∂τ_n/∂q (which holds the
    projector's derivative) with central differences at random states.

    Args:
        robot: Arm and task.
        samples: Number of random states (q near home, v and F standard normal).
        seed: Random seed.
        tolerance: Relative tolerance of each check.
    """
    rng = np.random.default_rng(seed)
    kin = TaskKinematics(robot)
    from ocr.control.defaults import default_nullspace_gains
    from ocr.control.nullspace import GravityTerm, NullSpaceGains, NullSpaceTerm

    gravity = GravityTerm(robot.model)
    null = None
    if robot.nv > robot.m:  # a null space: posture, damping and a barrier over the whole range
        ns = default_nullspace_gains(robot)
        assert ns is not None
        ns = NullSpaceGains.create(robot.nv, ns.stiffness, ns.damping,
                                   np.maximum(ns.limit_stiffness, 1.0), 0.45,
                                   metric=ns.metric)
        null = NullSpaceTerm(robot.model, ns, robot.q_home, kin.jacobian(robot.q_home))
    worst: dict[str, tuple[float, float]] = {}
    for _ in range(samples):
        q = robot.random_configuration(rng)
        v = rng.standard_normal(robot.nv)
        force = rng.standard_normal(robot.m)
        state = kin.compute(q, v)
        ref = fd_task_derivatives(kin, q, v, force)
        mine = {"J": state.J, "N": state.N, "dJtF_dq": state.dJtF_dq(force),
                "dg_dq": gravity.evaluate(q)[1]}
        ref["dg_dq"] = fd_derivative(robot.model, q, lambda qq: gravity.evaluate(qq)[0])
        if null is not None:
            mine["dtaun_dq"] = null.evaluate(q, v, state.J, state.H)[1]
            def tau_n(qq: np.ndarray, v: np.ndarray = v, null: NullSpaceTerm = null
                      ) -> np.ndarray:
                return null.evaluate(qq, v, kin.jacobian(qq), kin.compute(qq, v).H)[0]

            ref["dtaun_dq"] = fd_derivative(robot.model, q, tau_n)
        for key, value in mine.items():
            err = relative_error(value, ref[key])
            old = worst.get(key, (0.0, 0.0))
            worst[key] = (max(old[0], err[0]), max(old[1], err[1]))
    labels = {"J": "J = dx/dq", "N": "N = d(J qdot)/dq", "dJtF_dq": "d(J^T F)/dq",
              "dg_dq": "dg/dq (gravity feed-forward)",
              "dtaun_dq": "d(tau_n)/dq (null space, projector derivative)"}
    return [Check(labels[k], a, r, tolerance) for k, (a, r) in worst.items()]
