"""Forward dynamics of a model, integrated with classical RK4 on the configuration manifold.

Used by the simulated plant and by the controller's finite-difference reference. Stages move the
configuration with ``pinocchio.integrate``, so continuous joints (nq ≠ nv) are handled; for the
1-dof joints ocr supports, the tangent space is flat and ``q̇ = v`` holds in tangent coordinates.

Hot path (see docs/performance.md): when the configuration space is a vector space
(``nq == nv``: revolute and prismatic joints only, where ``pinocchio.integrate`` is exactly
``q + v``), the plant steps with an :class:`RK4Workspace`, which keeps each stage as one
preallocated vector ``[q, v, q̈]`` whose first 2n entries are the stage state and last 2n its
derivative, so each RK4 update is a single in-place operation with the same element-wise
arithmetic, in the same order, as the direct formulas: the results are bit for bit those of
:func:`rk4_step`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = ["RK4Workspace", "rk4_step"]


class RK4Workspace:
    """Preallocated stage buffers for :func:`rk4_step` on an n-dof vector-space model.

    Made once and reused by the plant; :func:`rk4_step` stays the general reference (any
    model, extra torque) for one-off calls.

    Args:
        nv: Number of velocity coordinates n (= nq).
    """

    def __init__(self, nv: int) -> None:
        n = int(nv)
        self.nv = n
        stages = np.zeros((4, 3 * n))
        self._y = [z[:2 * n] for z in stages]
        self._k = [z[n:] for z in stages]
        self._q = [z[:n] for z in stages]
        self._v = [z[n:2 * n] for z in stages]
        self._a = [z[2 * n:] for z in stages]
        self._t1, self._t2 = np.zeros(2 * n), np.zeros(2 * n)
        self._two = np.array(2.0)
        self._key: tuple[float, int] | None = None
        self._scales: tuple[np.ndarray, ...] = ()

    def step(self, model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
             tau: np.ndarray, dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """:func:`rk4_step` without extra torque, for ``model.nq == model.nv == self.nv``."""
        aba, multiply, add = pin.aba, np.multiply, np.add
        (q1, q2, q3, q4), (v1, v2, v3, v4), (a1, a2, a3, a4) = self._q, self._v, self._a
        y1, y2, y3, y4 = self._y
        k1, k2, k3, k4 = self._k
        t1, t2, two = self._t1, self._t2, self._two
        if self._key != (dt, substeps):  # scales as 0-d arrays: cheaper to broadcast
            h = dt / substeps
            self._key, self._scales = (dt, substeps), (np.array(0.5 * h), np.array(h),
                                                       np.array(h / 6.0))
        half, full, sixth = self._scales
        q1[:], v1[:] = q, v
        for _ in range(substeps):
            a1[:] = aba(model, data, q1, v1, tau)
            add(y1, multiply(half, k1, out=t1), out=y2)
            a2[:] = aba(model, data, q2, v2, tau)
            add(y1, multiply(half, k2, out=t1), out=y3)
            a3[:] = aba(model, data, q3, v3, tau)
            add(y1, multiply(full, k3, out=t1), out=y4)
            a4[:] = aba(model, data, q4, v4, tau)
            # y + h/6 (k1 + 2 k2 + 2 k3 + k4), summed left to right as in the direct formula.
            add(k1, multiply(two, k2, out=t1), out=t1)
            add(t1, multiply(two, k3, out=t2), out=t1)
            add(t1, k4, out=t1)
            add(y1, multiply(sixth, t1, out=t1), out=y1)
        return q1.copy(), v1.copy()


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
