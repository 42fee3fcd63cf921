"""The cheaper sensitivity schemes of :class:`ocr.control.sensitivity.SensitivityPropagator`.

Each advances (S_q, S_v) over one control period with the torque τ and D = ∂τ/∂u held, for the
variational equation ``Ṡ_q = S_v, Ṡ_v = A_q S_q + A_v S_v + M⁻¹ D`` (docs/method.md, "Cheaper
sensitivity steps"):

- ``"heun"``: Heun's method (explicit trapezoid, RK2) on the state and the variational equation
  together, 2 ``computeABADerivatives`` per substep. As for RK4, this is exactly the derivative
  of the Heun step map of the state (:func:`heun_state_step`); its local error against the
  derivative of the exact flow is O(h³).
- ``"rk4-frozen"``: one ``computeABADerivatives`` per period, at the sample (q, v, τ); the
  variational equation with A_q, A_v, M⁻¹ held at those values (the derivative of the flow of
  the dynamics linearised at the sample) is integrated by RK4 in ``substeps`` steps. It drops
  the coefficients' change over the period: local error O(h²) in S_v, O(h³) in S_q.
- ``"euler"``: explicit Euler, 1 call per substep: the derivative of the Euler step map
  (:func:`euler_state_step`), local error O(h²); S_q gains nothing from M⁻¹ D in the first
  period (the measurement that rules it out is in docs/performance.md).

The state steps (no sensitivities) are the reference maps the tests and ``ocr verify``
differentiate numerically.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["LOW_ORDER", "euler_state_step", "frozen_step", "heun_state_step", "heun_step",
           "euler_step"]

LOW_ORDER = ("heun", "rk4-frozen", "euler")
"""The schemes of this module (cheaper than ``"rk4"``)."""


def _advance(model: pin.Model, q: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """q ⊕ dx (plain addition when nq == nv)."""
    return q + dx if model.nq == model.nv else pin.integrate(model, q, dx)


def _rates(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
           s_q: np.ndarray, s_v: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q̈ (a copy) and Ṡ_v = A_q S_q + A_v S_v + M⁻¹ D at (q, v) with τ held."""
    dq, dv, minv = pin.computeABADerivatives(model, data, q, v, tau)
    rate = dq.dot(s_q)
    rate += dv.dot(s_v)
    rate += minv.dot(d)
    return data.ddq.copy(), rate


def heun_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
               tau: np.ndarray, s_q: np.ndarray, s_v: np.ndarray, d: np.ndarray, dt: float,
               substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(S_q, S_v) after ``dt`` by Heun's method on (q, S_q) with velocities (v, S_v).

    Args:
        model, data: The controller's Pinocchio model and a data of it (overwritten).
        q, v: State at the sample, of shapes (nq,), (n,).
        tau: Torque held [N m], of shape (n,).
        s_q, s_v: Sensitivities at the sample, of shape (n, c).
        d: ∂τ/∂u held over the period, of shape (n, c).
        dt: Period [s]; substeps: Heun steps in it.
    """
    h = dt / int(substeps)
    half = 0.5 * h
    for k in range(int(substeps)):
        a0, r0 = _rates(model, data, q, v, tau, s_q, s_v, d)
        v1, sv1 = v + h * a0, s_v + h * r0
        a1, r1 = _rates(model, data, _advance(model, q, h * v), v1, tau, s_q + h * s_v, sv1, d)
        s_q = s_q + half * (s_v + sv1)
        s_v = s_v + half * (r0 + r1)
        if k + 1 < substeps:
            q = _advance(model, q, half * (v + v1))
            v = v + half * (a0 + a1)
    return s_q, s_v


def euler_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
               tau: np.ndarray, s_q: np.ndarray, s_v: np.ndarray, d: np.ndarray, dt: float,
               substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(S_q, S_v) after ``dt`` by explicit Euler on (q, S_q) with velocities (v, S_v)
    (arguments as :func:`heun_step`)."""
    h = dt / int(substeps)
    for k in range(int(substeps)):
        a0, r0 = _rates(model, data, q, v, tau, s_q, s_v, d)
        s_q, s_v = s_q + h * s_v, s_v + h * r0
        if k + 1 < substeps:
            q, v = _advance(model, q, h * v), v + h * a0
    return s_q, s_v


def frozen_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
               tau: np.ndarray, s_q: np.ndarray, s_v: np.ndarray, d: np.ndarray, dt: float,
               substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(S_q, S_v) after ``dt``: RK4 in ``substeps`` steps on the variational equation with
    A_q, A_v and M⁻¹ held at their values at (q, v, τ) (one ``computeABADerivatives``;
    arguments as :func:`heun_step`)."""
    dq, dv, minv = pin.computeABADerivatives(model, data, q, v, tau)
    g = minv.dot(d)

    def rate(sq: np.ndarray, sv: np.ndarray) -> np.ndarray:
        r = dq.dot(sq)
        r += dv.dot(sv)
        r += g
        return r

    h = dt / int(substeps)
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(int(substeps)):
        k1 = rate(s_q, s_v)
        q2, v2 = s_q + half * s_v, s_v + half * k1
        k2 = rate(q2, v2)
        q3, v3 = s_q + half * v2, s_v + half * k2
        k3 = rate(q3, v3)
        q4, v4 = s_q + h * v3, s_v + h * k3
        k4 = rate(q4, v4)
        s_q = s_q + sixth * (((s_v + 2.0 * v2) + 2.0 * v3) + v4)
        s_v = s_v + sixth * (((k1 + 2.0 * k2) + 2.0 * k3) + k4)
    return s_q, s_v


def heun_state_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                    tau: np.ndarray, dt: float, substeps: int = 1
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) after ``dt`` by Heun's method with τ held: the map ``"heun"`` differentiates."""
    h = dt / int(substeps)
    for _ in range(int(substeps)):
        a0 = pin.aba(model, data, q, v, tau).copy()
        v1 = v + h * a0
        a1 = pin.aba(model, data, _advance(model, q, h * v), v1, tau).copy()
        q, v = _advance(model, q, 0.5 * h * (v + v1)), v + 0.5 * h * (a0 + a1)
    return q, v


def euler_state_step(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                    tau: np.ndarray, dt: float, substeps: int = 1
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) after ``dt`` by explicit Euler with τ held: the map ``"euler"`` differentiates."""
    h = dt / int(substeps)
    for _ in range(int(substeps)):
        a0 = pin.aba(model, data, q, v, tau).copy()
        q, v = _advance(model, q, h * v), v + h * a0
    return q, v
