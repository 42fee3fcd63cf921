"""SO(3) helpers for orientation tasks: the log map's Jacobian, its derivative, interpolation.

Conventions (checked against Pinocchio 4.1.0 by central differences in tests/test_tasks.py):

- ``pin.log3(R)`` is the rotation vector φ with ``R = exp([φ]×)``, angle ``θ = |φ| ∈ [0, π]``.
- ``A(φ) = J_r⁻¹(φ) = I + ½[φ]× + c(θ)[φ]×²``, ``c(θ) = 1/θ² − cot(θ/2)/(2θ)``, is
  ``pin.Jlog3(R)``: ``log(R exp(δ)) = log(R) + A δ`` (a perturbation on the right, in body axes),
  and ``Aᵀ = J_l⁻¹(φ)``: ``log(exp(δ) R) = log(R) + Aᵀ δ`` (on the left, in world axes).
- ``D[j] = ∂A/∂φ_j = ½[e_j]× + c ([e_j]×[φ]× + [φ]×[e_j]×) + (c'(θ)/θ) φ_j [φ]×²``.

``c`` and ``c'/θ`` are finite on [0, π] (``c(π) = 1/π²``); below θ = 0.3 their Taylor series
replace the closed forms, which lose digits to cancellation there. A is singular only at
θ = 2π, outside the log map's range; log3 itself jumps at θ = π (φ and −φ name one rotation).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

__all__ = ["inv_right_jacobian", "inv_right_jacobian_derivative", "log_coefficients", "skew",
           "slerp"]

_BASIS = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
                   [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
                   [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
"""``[e_j]×`` for j = 0, 1, 2, of shape (3, 3, 3)."""

_HALF_BASIS = 0.5 * _BASIS
_I3 = np.eye(3)
_SYM = (np.einsum("im,jl->jilm", _I3, _I3) + np.einsum("ji,lm->jilm", _I3, _I3)
        - 2.0 * np.einsum("jm,il->jilm", _I3, _I3))
"""``_SYM @ φ = [e_j]×[φ]× + [φ]×[e_j]× = φ e_jᵀ + e_j φᵀ − 2 φ_j I``, of shape (3, 3, 3, 3)."""

_SERIES = 0.3
"""Below this angle [rad] c and c'/θ come from their series (error < 1e-12 relative)."""

# c(θ) = Σ a_k θ^k (even k), from cot x = 1/x − x/3 − x³/45 − 2x⁵/945 − x⁷/4725 − 2x⁹/93555
# − 1382 x¹¹/638512875 at x = θ/2.
_A0, _A2, _A4, _A6, _A8 = 1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160
_A10 = 1382 / (4096 * 638512875)


def skew(w: np.ndarray) -> np.ndarray:
    """``[w]×`` of shape (3, 3), so that ``[w]× u = w × u``."""
    return np.asarray(w, dtype=float).dot(_BASIS.reshape(3, 9)).reshape(3, 3)


def log_coefficients(theta: float) -> tuple[float, float]:
    """``(c(θ), c'(θ)/θ)`` of :func:`inv_right_jacobian` and its derivative, θ in [0, π]."""
    if theta < _SERIES:
        t2 = theta * theta
        c = _A0 + t2 * (_A2 + t2 * (_A4 + t2 * (_A6 + t2 * (_A8 + t2 * _A10))))
        dc = 2 * _A2 + t2 * (4 * _A4 + t2 * (6 * _A6 + t2 * (8 * _A8 + t2 * 10 * _A10)))
        return c, dc
    half = 0.5 * theta
    s, co = math.sin(half), math.cos(half)
    cot = co / s
    c = 1.0 / theta**2 - cot / (2.0 * theta)
    dc = -2.0 / theta**3 + 1.0 / (4.0 * theta * s * s) + cot / (2.0 * theta**2)
    return c, dc / theta


def inv_right_jacobian(phi: np.ndarray) -> np.ndarray:
    """``A(φ) = J_r⁻¹(φ)`` of shape (3, 3) (``pin.Jlog3(exp3(φ))``), |φ| ≤ π."""
    theta2 = float(phi.dot(phi))
    c, _ = log_coefficients(math.sqrt(theta2))
    return _I3 + 0.5 * skew(phi) + c * (phi[:, None] * phi - theta2 * _I3)


def inv_right_jacobian_derivative(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A, D)``: A (3, 3) as :func:`inv_right_jacobian` and ``D[j] = ∂A/∂φ_j`` (3, 3, 3)."""
    theta2 = float(phi.dot(phi))
    c, dc = log_coefficients(math.sqrt(theta2))
    P2 = phi[:, None] * phi - theta2 * _I3  # [φ]×²
    A = _I3 + 0.5 * skew(phi) + c * P2
    D = _SYM.dot(c * phi)
    D += _HALF_BASIS
    D += (dc * phi)[:, None, None] * P2
    return A, D


def slerp(r0: np.ndarray, r1: np.ndarray, s: float, sd: float = 0.0, sdd: float = 0.0
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodesic from r0 to r1 at the time scaling s(t), with its world-frame rates.

    ``R(s) = R₀ exp(s φ)``, ``φ = log(R₀ᵀ R₁)`` (the shorter way; at exactly π, log3's choice).
    Since ``exp(s φ)`` commutes with φ, the world angular velocity is ``ω = R₀ φ ṡ`` and the
    angular acceleration ``ω̇ = R₀ φ s̈`` (a fixed axis).

    Args:
        r0, r1: Key rotations (3, 3).
        s, sd, sdd: The scaling s ∈ [0, 1] and its first two time derivatives [1/s, 1/s²].

    Returns:
        Rotation (3, 3), angular velocity [rad/s] (3,), angular acceleration [rad/s²] (3,).
    """
    r0 = np.asarray(r0, dtype=float)
    phi = pin.log3(r0.T @ np.asarray(r1, dtype=float))
    axis = r0 @ phi  # R₀ φ, in world axes
    return r0 @ pin.exp3(s * phi), axis * sd, axis * sdd
