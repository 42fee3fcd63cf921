"""Update rules of the optimal part: how the optimiser's state moves each period.

Both rules descend the same cost I = ½ wᵀ K_o w, w = α e + ė, through the closed-loop
sensitivities (∂w/∂(state) = −G):

- ``"gradient"``: the paper's step (11), τ_o ← τ_o + s ⊙ (Gᵀ K_o w) on a joint-torque state,
  with s = γ T_s (flow reading) or γ (per-sample reading). Its scale depends on the arm (G does),
  so γ needs per-arm tuning.
- ``"gauss-newton"``: a damped Gauss-Newton (Levenberg-Marquardt) step on a task-force state F_o,
  τ_o = J(q)ᵀ F_o (so τ_o is always in the span of Jᵀ and cannot pump torque into the null
  space). With G = ∂(−w)/∂F_o of shape (m, m), the step asks the predicted w to shrink by the
  fraction η = T_s / T_c per period:

      ΔF = η (Gᵀ K_o G + λ I)⁻¹ Gᵀ K_o w,   λ = λ_rel trace(Gᵀ K_o G) / m,

  the minimiser of ½ |η w − G ΔF|²_{K_o} + ½ λ |ΔF|². Scaling the arm's masses (hence G by
  1/c) scales ΔF by c: the closed loop is the same, and one time constant T_c [s] fits every
  arm. η ramps linearly from 0 over the first T_c (``ramp``), while S is still small.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocr.control.constants import LM_DAMPING, TIME_CONSTANT
from ocr.control.gains import as_vector
from ocr.exceptions import GainError

__all__ = ["UPDATE_RULES", "GaussNewtonGains", "clamp_task_force", "gauss_newton_step"]

UPDATE_RULES = ("gradient", "gauss-newton")


@dataclass(frozen=True)
class GaussNewtonGains:
    """Settings of the Gauss-Newton update rule.

    Attributes:
        time_constant: T_c [s]: the predicted w shrinks by T_s / T_c per period; > 0.
        damping: λ relative to trace(Gᵀ K_o G) / m, dimensionless, > 0.
        ramp: Ramp the rate η linearly from 0 to T_s / T_c over the first T_c.
    """

    time_constant: float = TIME_CONSTANT
    damping: float = LM_DAMPING
    ramp: bool = True

    @classmethod
    def create(cls, time_constant: float = TIME_CONSTANT, damping: float = LM_DAMPING,
               ramp: bool = True) -> GaussNewtonGains:
        """Validated settings.

        Raises:
            GainError: a non-positive or non-finite time constant or damping.
        """
        tc = float(as_vector(time_constant, 1, "time_constant", sign="positive")[0])
        lam = float(as_vector(damping, 1, "damping", sign="positive")[0])
        if not isinstance(ramp, bool):
            raise GainError(f"ramp must be true or false, got {ramp!r}")
        return cls(tc, lam, ramp)

    def rate(self, elapsed: float, sample_time: float) -> float:
        """η at ``elapsed`` seconds since the start: T_s / T_c, ramped over the first T_c."""
        if sample_time > self.time_constant:
            raise GainError(f"time_constant {self.time_constant:g} s is shorter than the "
                            f"sample time {sample_time:g} s")
        eta = sample_time / self.time_constant
        if self.ramp and elapsed < self.time_constant:
            eta *= elapsed / self.time_constant
        return eta


def gauss_newton_step(g: np.ndarray, w: np.ndarray, k_o: np.ndarray, eta: float,
                      damping: float, weights: np.ndarray | None = None) -> np.ndarray:
    """ΔF = η (Gᵀ K G + λ W⁻²)⁻¹ Gᵀ K w, K = W K_o W, λ = damping · trace(W Gᵀ K G W) / m.

    W = diag(weights) makes the axes commensurate (metres per unit: 1 on linear axes, the
    task's length scale on rotational ones, :attr:`ocr.kinematics.tasks.Task.weights`): the
    step is the plain one in the weighted coordinates W w [m/s] and W⁻¹ F [N], so K_o and λ
    mean the same on every axis. Without weights (a position task) W = I.

    Args:
        g: G = −∂w/∂F_o, of shape (m, m) ([m/(N s)] on linear axes).
        w: α e + ė, of shape (m,) ([m/s] on linear axes).
        k_o: Diagonal of K_o (on the weighted w), of shape (m,).
        eta: Fraction of w to remove this period.
        damping: λ relative to the mean eigenvalue of the weighted Gᵀ K_o G.
        weights: Diagonal of W, of shape (m,), or None for W = I.

    Returns:
        ΔF [N, N m], of shape (m,); zero while G is zero (at the first sample).
    """
    if weights is not None:
        g = weights[:, None] * g * weights[None, :]
        return weights * gauss_newton_step(g, weights * w, k_o, eta, damping)
    kg = k_o[:, None] * g
    normal = g.T.dot(kg)
    scale = float(np.trace(normal)) / normal.shape[0]
    if not (scale > 0.0) or eta == 0.0:
        return np.zeros(g.shape[1])
    normal.reshape(-1)[::normal.shape[0] + 1] += damping * scale
    return eta * np.linalg.solve(normal, kg.T.dot(w))


def clamp_task_force(force: np.ndarray, J: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """F_o scaled down so that every |Jᵀ F_o| stays within the torque bound.

    Args:
        force: F_o [N], of shape (m,).
        J: Task Jacobian at the sample, of shape (m, n).
        bound: Per-joint torque bound [N m], of shape (n,).

    Returns:
        F_o / max(1, max_i |(Jᵀ F_o)_i| / bound_i), of shape (m,).
    """
    ratio = float(np.max(np.abs(J.T.dot(force)) / bound))
    return force / ratio if ratio > 1.0 else force
