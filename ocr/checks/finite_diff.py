"""Central finite differences on the configuration manifold, for tests and ``ocr verify``.

Configurations are perturbed with ``pinocchio.integrate`` along each tangent direction, so
these references are valid for continuous joints (nq ≠ nv). Never used on a hot path.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ocr.kinematics.task import TaskKinematics

__all__ = ["fd_derivative", "fd_task_derivatives"]


def fd_derivative(
    model: pin.Model, q: np.ndarray, fun: Callable[[np.ndarray], np.ndarray], h: float = 1e-6
) -> np.ndarray:
    """Central difference of ``fun`` at q along each tangent direction.

    Returns:
        Array of shape ``fun(q).shape + (nv,)``: the last axis indexes the direction.
    """
    columns = []
    for k in range(model.nv):
        dq = np.zeros(model.nv)
        dq[k] = h
        plus = np.asarray(fun(pin.integrate(model, q, dq)), dtype=float)
        minus = np.asarray(fun(pin.integrate(model, q, -dq)), dtype=float)
        columns.append((plus - minus) / (2.0 * h))
    return np.stack(columns, axis=-1)


def fd_task_derivatives(
    kin: TaskKinematics, q: np.ndarray, v: np.ndarray, force: np.ndarray, h: float = 1e-6
) -> dict[str, np.ndarray]:
    """Finite-difference references for J, N and ∂(Jᵀ F)/∂q at (q, v) and force F.

    Returns:
        ``{"J": (m, n), "N": (m, n), "dJtF_dq": (n, n)}``.
    """
    return {
        "J": fd_derivative(kin.model, q, kin.position, h),
        "N": fd_derivative(kin.model, q, lambda qq: kin.jacobian(qq) @ v, h),
        "dJtF_dq": fd_derivative(kin.model, q, lambda qq: kin.jacobian(qq).T @ force, h),
    }
