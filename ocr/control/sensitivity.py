"""Propagation of the closed-loop sensitivities S_q = ∂q/∂τ_o, S_v = ∂q̇/∂τ_o over a period.

Between samples the torque is held, so its derivative ``D = ∂τ/∂τ_o`` is constant over the
period, and the sensitivities obey the variational equation of the robot (13):

    Ṡ_q = S_v,    Ṡ_v = A_q S_q + A_v S_v + M⁻¹ D,

with ``A_q = ∂q̈/∂q``, ``A_v = ∂q̈/∂q̇`` and ``M⁻¹ = ∂q̈/∂τ`` from Pinocchio's
``computeABADerivatives``, evaluated along the controller's own model prediction from the
measured state. The analytic scheme applies classical RK4 to the state and the variational
equation together; for an explicit Runge-Kutta method this is exactly the derivative of the
RK4 step map, so S matches the finite-difference sensitivity of a plant integrated the same way
to rounding. The finite-difference reference differentiates that step map numerically.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.robots.dynamics import rk4_step

__all__ = ["SCHEMES", "SensitivityPropagator"]

SCHEMES = ("rk4", "finite-difference")


class SensitivityPropagator:
    """Advances (S_q, S_v) over one control period with the torque held.

    Args:
        model: The controller's Pinocchio model.
        scheme: ``"rk4"`` (analytic, the default) or ``"finite-difference"`` (reference mode,
            for tests and benchmarks only: 6n RK4 state steps per period).
        substeps: RK4 steps per period.
    """

    def __init__(self, model: pin.Model, scheme: str = "rk4", substeps: int = 1) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"sensitivity scheme {scheme!r} is not one of {SCHEMES}")
        self.model = model
        self.data = model.createData()
        self.scheme = scheme
        self.substeps = int(substeps)

    def _rates(self, q, v, tau, s_q, s_v, d):
        pin.computeABADerivatives(self.model, self.data, q, v, tau)
        data = self.data
        a = data.ddq.copy()
        ds_v = data.ddq_dq @ s_q + data.ddq_dv @ s_v + data.Minv @ d
        return a, ds_v

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, s_q: np.ndarray,
             s_v: np.ndarray, d: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(S_q, S_v) at the next sample.

        Args:
            q, v: Measured state at the sample, of shapes (nq,), (n,).
            tau: Torque held over the period [N m], of shape (n,).
            s_q, s_v: Sensitivities at the sample, of shape (n, n).
            d: ``∂τ/∂τ_o`` at the sample (saturation mask applied), of shape (n, n).
            dt: Period [s].
        """
        if self.scheme == "finite-difference":
            return self._step_fd(q, v, tau, s_q, s_v, d, dt)
        model = self.model
        h = dt / self.substeps
        for _ in range(self.substeps):
            a1, r1 = self._rates(q, v, tau, s_q, s_v, d)
            q2, v2 = pin.integrate(model, q, 0.5 * h * v), v + 0.5 * h * a1
            sq2, sv2 = s_q + 0.5 * h * s_v, s_v + 0.5 * h * r1
            a2, r2 = self._rates(q2, v2, tau, sq2, sv2, d)
            q3, v3 = pin.integrate(model, q, 0.5 * h * v2), v + 0.5 * h * a2
            sq3, sv3 = s_q + 0.5 * h * sv2, s_v + 0.5 * h * r2
            a3, r3 = self._rates(q3, v3, tau, sq3, sv3, d)
            q4, v4 = pin.integrate(model, q, h * v3), v + h * a3
            sq4, sv4 = s_q + h * sv3, s_v + h * r3
            a4, r4 = self._rates(q4, v4, tau, sq4, sv4, d)
            q_next = pin.integrate(model, q, (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4))
            v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            s_q, s_v = (s_q + (h / 6.0) * (s_v + 2.0 * sv2 + 2.0 * sv3 + sv4),
                        s_v + (h / 6.0) * (r1 + 2.0 * r2 + 2.0 * r3 + r4))
            q = q_next
        return s_q, s_v

    def _step_fd(self, q, v, tau, s_q, s_v, d, dt, h: float = 1e-6):
        """Reference: central differences of the RK4 step map in q (tangent), v and τ."""
        model, n = self.model, self.model.nv

        def flow(qq, vv, tt):
            q1, v1 = rk4_step(model, self.data, qq, vv, tt, dt, self.substeps)
            return q1, v1

        q_ref, _ = flow(q, v, tau)
        phi = np.zeros((2 * n, 3 * n))  # columns: δq, δv, δτ
        for k in range(3 * n):
            delta = np.zeros(n)
            delta[k % n] = h
            out = []
            for sign in (1.0, -1.0):
                if k < n:
                    args = (pin.integrate(model, q, sign * delta), v, tau)
                elif k < 2 * n:
                    args = (q, v + sign * delta, tau)
                else:
                    args = (q, v, tau + sign * delta)
                q1, v1 = flow(*args)
                out.append(np.concatenate([pin.difference(model, q_ref, q1), v1]))
            phi[:, k] = (out[0] - out[1]) / (2.0 * h)
        s = phi[:, :n] @ s_q + phi[:, n:2 * n] @ s_v + phi[:, 2 * n:] @ d
        return s[:n], s[n:]
