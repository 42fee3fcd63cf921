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

Both schemes run on :class:`ocr.robots.dynamics.RK4`, the integrator the plant uses: the state
and the sensitivities are one second-order system ``(q, S_q)`` with velocities ``(v, S_v)``,
integrated on stacked, preallocated stages. The cheaper schemes (``"heun"``, ``"rk4-frozen"``,
``"euler"``: 2, 1 and 1 ``computeABADerivatives`` per period instead of 4) are in
:mod:`ocr.control.schemes`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.control import schemes
from ocr.robots.dynamics import RK4, rk4_step

__all__ = ["SCHEMES", "SensitivityPropagator"]

SCHEMES = ("rk4", *schemes.LOW_ORDER, "finite-difference")
"""The sensitivity schemes: the analytic RK4 (the default), the cheaper ones of
:mod:`ocr.control.schemes`, and the finite-difference reference."""
_LOW_ORDER = {"heun": schemes.heun_step, "rk4-frozen": schemes.frozen_step,
              "euler": schemes.euler_step}


class SensitivityPropagator:
    """Advances (S_q, S_v) over one control period with the torque held.

    Args:
        model: The controller's Pinocchio model.
        scheme: ``"rk4"`` (analytic, the default), ``"heun"``, ``"rk4-frozen"`` or
            ``"euler"`` (cheaper: :mod:`ocr.control.schemes`), or ``"finite-difference"``
            (reference mode, for tests and benchmarks only: 6n RK4 state steps per period).
        substeps: Integration steps per period.
        columns: Columns of S (the size of the decision variable), default n.
    """

    def __init__(self, model: pin.Model, scheme: str = "rk4", substeps: int = 1,
                 columns: int | None = None) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"sensitivity scheme {scheme!r} is not one of {SCHEMES}")
        self.model = model
        self.data = model.createData()
        self.scheme = scheme
        self.substeps = int(substeps)
        self.columns = model.nv if columns is None else int(columns)
        self._rk4 = RK4(model, extra=model.nv * self.columns)

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, s_q: np.ndarray,
             s_v: np.ndarray, d: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(S_q, S_v) at the next sample.

        Args:
            q, v: Measured state at the sample, of shapes (nq,), (n,).
            tau: Torque held over the period [N m], of shape (n,).
            s_q, s_v: Sensitivities at the sample, of shape (n, columns).
            d: ``∂τ/∂u`` at the sample (saturation mask applied), of shape (n, columns).
            dt: Period [s].
        """
        if self.scheme == "finite-difference":
            return self._step_fd(q, v, tau, s_q, s_v, d, dt)
        if self.scheme in _LOW_ORDER:
            return _LOW_ORDER[self.scheme](self.model, self.data, q, v, tau, s_q, s_v, d, dt,
                                           self.substeps)
        model, data, n, c = self.model, self.data, self.model.nv, self.columns
        derivatives = pin.computeABADerivatives

        def rates(q_i, v_i, sq_i, sv_i, a_i, r_i):
            dq, dv, minv = derivatives(model, data, q_i, v_i, tau)
            a_i[:] = data.ddq
            r_i = r_i.reshape(n, c)
            dq.dot(sq_i.reshape(n, c), out=r_i)
            r_i += dv.dot(sv_i.reshape(n, c))
            r_i += minv.dot(d)

        rk4 = self._rk4
        rk4.load(q, v, s_q, s_v)
        rk4.step(rates, dt, self.substeps)
        return rk4.x_extra.reshape(n, c), rk4.v_extra.reshape(n, c)

    def _step_fd(self, q, v, tau, s_q, s_v, d, dt, h: float = 1e-6):
        """Reference: central differences of the RK4 step map in q (tangent), v and τ."""
        model, n = self.model, self.model.nv

        def flow(qq, vv, tt):
            q1, v1 = rk4_step(model, self.data, qq, vv, tt, dt, self.substeps)
            return q1, v1

        q_ref, _ = flow(q, v, tau)
        phi = np.zeros((2 * n, 3 * n))  # columns: δq, δv, δτ (any width of S and D after)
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
