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

Hot path (see docs/performance.md): when the configuration space is a vector space
(``nq == nv``, no continuous joints, so ``pinocchio.integrate`` is plain addition) each RK4 stage
lives in one preallocated vector laid out ``[q, S_q, v, S_v, q̈, Ṡ_v]`` (blocks of n and n²
entries): its first two thirds are the stage value y = (q, S_q, v, S_v) and its last two thirds
the stage derivative k = (v, S_v, q̈, Ṡ_v), both contiguous, so every RK4 update is one
operation on the whole stage, with the same element-wise arithmetic, in the same order, as the
direct formulas (so the same results, bit for bit, on this machine's BLAS).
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
        self._flat = model.nq == model.nv
        if self._flat:
            self._stages = _Stages(model.nv)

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
        if self._flat:
            return self._step_flat(q, v, tau, s_q, s_v, d, dt)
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

    def _step_flat(self, q, v, tau, s_q, s_v, d, dt):
        """RK4 on the stacked stages (nq == nv): the arithmetic of :meth:`step`, bit for bit."""
        model, data, st = self.model, self.data, self._stages
        derivatives, multiply, add = pin.computeABADerivatives, np.multiply, np.add
        y1, (k1, k2, k3, k4), t1, t2, two = st.y[0], st.k, st.t1, st.t2, st.two
        st.q[0][:], st.sq[0][:], st.v[0][:], st.sv[0][:] = q, s_q, v, s_v
        scales = st.scales(dt, self.substeps)
        for _ in range(self.substeps):
            for q_i, v_i, a_i, sq_i, sv_i, r_i, k_i, y_next, which in st.plan:
                dq, dv, minv = derivatives(model, data, q_i, v_i, tau)
                a_i[:] = data.ddq
                dq.dot(sq_i, out=r_i)
                r_i += dv.dot(sv_i)
                r_i += minv.dot(d)
                if y_next is not None:  # the next stage: y1 + (h/2 or h) k_i
                    add(y1, multiply(scales[which], k_i, out=t1), out=y_next)
            # y1 + h/6 (k1 + 2 k2 + 2 k3 + k4), summed left to right as in the direct formula.
            add(k1, multiply(two, k2, out=t1), out=t1)
            add(t1, multiply(two, k3, out=t2), out=t1)
            add(t1, k4, out=t1)
            add(y1, multiply(scales[2], t1, out=t1), out=y1)
        return st.sq[0].copy(), st.sv[0].copy()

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


class _Stages:
    """Preallocated RK4 stages of the state and sensitivities, with named views into them."""

    def __init__(self, n: int) -> None:
        size = n + n * n  # one block: a vector and a matrix
        self.buffer = np.zeros((4, 3 * size))
        self.y = [b[:2 * size] for b in self.buffer]
        self.k = [b[size:] for b in self.buffer]
        self.q = [b[:n] for b in self.buffer]
        self.sq = [b[n:size].reshape(n, n) for b in self.buffer]
        self.v = [b[size:size + n] for b in self.buffer]
        self.sv = [b[size + n:2 * size].reshape(n, n) for b in self.buffer]
        self.a = [b[2 * size:2 * size + n] for b in self.buffer]
        self.r = [b[2 * size + n:].reshape(n, n) for b in self.buffer]
        # Per stage: its views, the next stage's value, and which scale (h/2, h) leads there.
        self.plan = [(self.q[i], self.v[i], self.a[i], self.sq[i], self.sv[i], self.r[i],
                      self.k[i], self.y[i + 1] if i < 3 else None, (0, 0, 1, None)[i])
                     for i in range(4)]
        self.t1, self.t2 = np.zeros(2 * size), np.zeros(2 * size)
        self.two = np.array(2.0)
        self._key: tuple[float, int] | None = None
        self._scales: tuple[np.ndarray, np.ndarray, np.ndarray] = ()

    def scales(self, dt: float, substeps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h/2, h, h/6)`` for h = dt / substeps, as 0-d arrays (cheaper to broadcast)."""
        if self._key != (dt, substeps):
            h = dt / substeps
            self._key = (dt, substeps)
            self._scales = (np.array(0.5 * h), np.array(h), np.array(h / 6.0))
        return self._scales
