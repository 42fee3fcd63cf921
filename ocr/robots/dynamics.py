"""Forward dynamics of a model, integrated with classical RK4 on the configuration manifold.

Used by the simulated plant and by the controller's finite-difference reference. Stages move the
configuration with ``pinocchio.integrate``, so continuous joints (nq ≠ nv) are handled; for the
1-dof joints ocr supports, the tangent space is flat and ``q̇ = v`` holds in tangent coordinates.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = ["rk4_step"]


def rk4_step(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    dt: float,
    substeps: int = 1,
    extra_torque: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance ``M q̈ + C q̇ + g = τ (+ extra_torque(q, v))`` by ``dt`` with τ held.

    Args:
        model: Pinocchio model.
        data: Its data (overwritten).
        q: Configuration, of shape (nq,).
        v: Velocity [rad/s], of shape (nv,).
        tau: Joint torque [N m] held over the step, of shape (nv,).
        dt: Step [s].
        substeps: Number of RK4 steps of ``dt / substeps``.
        extra_torque: Optional state-dependent torque (e.g. friction) added to τ.

    Returns:
        ``(q, v)`` at ``t + dt``.
    """
    h = dt / substeps
    aba = pin.aba
    integrate = pin.integrate
    for _ in range(substeps):
        if extra_torque is None:
            a1 = aba(model, data, q, v, tau).copy()
            v2 = v + 0.5 * h * a1
            q2 = integrate(model, q, 0.5 * h * v)
            a2 = aba(model, data, q2, v2, tau).copy()
            v3 = v + 0.5 * h * a2
            q3 = integrate(model, q, 0.5 * h * v2)
            a3 = aba(model, data, q3, v3, tau).copy()
            v4 = v + h * a3
            q4 = integrate(model, q, h * v3)
            a4 = aba(model, data, q4, v4, tau).copy()
        else:
            a1 = aba(model, data, q, v, tau + extra_torque(q, v)).copy()
            v2 = v + 0.5 * h * a1
            q2 = integrate(model, q, 0.5 * h * v)
            a2 = aba(model, data, q2, v2, tau + extra_torque(q2, v2)).copy()
            v3 = v + 0.5 * h * a2
            q3 = integrate(model, q, 0.5 * h * v2)
            a3 = aba(model, data, q3, v3, tau + extra_torque(q3, v3)).copy()
            v4 = v + h * a3
            q4 = integrate(model, q, h * v3)
            a4 = aba(model, data, q4, v4, tau + extra_torque(q4, v4)).copy()
        q = integrate(model, q, (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4))
        v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q, v
