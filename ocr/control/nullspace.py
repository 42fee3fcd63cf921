"""Extra terms of the controller's torque τ_c with their exact derivatives: gravity feed-forward,
null-space posture and joint-limit avoidance.

Every term added to τ_c(q, q̇) (the torque before τ_o) changes the closed-loop sensitivity
through T_q = ∂τ_c/∂q and T_v = ∂τ_c/∂q̇ (docs/method.md). Each term here returns its torque
together with those two derivatives, from analytical algorithms only.

Null space (n > m): with a constant symmetric metric W, A = J W Jᵀ + ε I and P = I − Jᵀ A⁻¹ J W
(ε fixed at construction, relative to the arm's scale trace(J W Jᵀ)/m at the rest posture),

    τ_n = P u,   u = K_n (q_rest ⊖ q) − (B_n + c_l(q)) q̇ + u_l(q),
    u_l,i = k_l,i (δ_i²/s_i − δ_i) (away from the limit) for a margin s_i < δ_i,
    c_l,i = c_i (δ_d,i/s_i − 1) for s_i < δ_d,i = δ_i / 2 while q_i approaches that limit,
            held below δ_i / 4 (zero for a joint moving away),

W is the identity (``metric = "identity"``, the kinematic projector) or M⁻¹ at the rest posture
scaled to a unit mean diagonal (``metric = "inertia"``, the default of :mod:`ocr.control.defaults`).
With W = M⁻¹(q) the projected torque gives the task no acceleration (J M⁻¹ τ_n = 0, the
dynamically consistent projector); the kinematic one only removes the static task force, so on an
arm with light joints, whose M⁻¹ is far from a multiple of I, P u accelerates the tool and the
optimiser spends its force fighting the posture (random arms with 0.05 N m wrists tracked 7-170x
worse). W is frozen at the rest posture, so it is a constant and the derivatives below stay exact.

u_l the negative gradient of a barrier acting in a band δ_i = β (hi_i − lo_i) inside each bounded
joint's range, s_i = q_i − lo_i or hi_i − q_i the margin to the nearer limit: zero at the band's
edge and growing like 1/s_i towards the limit (its stiffness k_l δ²/s² grows without bound); it is
held constant for s_i < δ_i / 100 (beyond the limit too), so it stays finite. A spring that
stiff with only the posture's damper rings: 1.4 % of a range from a limit the barrier is 800
times stiffer than the posture spring, and B_n, sized for K_n, leaves it a damping ratio of
0.04 (random-122-zero whipped to 48 mm there). The barrier's damper c_l grows like the square
root of its stiffness, so its damping ratio stays put where the barrier is stiff: it acts only in
the band's inner half (in the outer half the barrier is soft, and a damper there would only drag
the task's own motion of the joint), only on a joint moving towards the limit (a velocity damper:
the motion back out is free, and half of the encoders' velocity noise is not fed through it), and
it is held below a quarter of the band (deeper it would outrun the sampled loop). Its
derivatives, with dJ_k = ∂J/∂q_k taken from the task Hessian H and y = A⁻¹ J W u (T_v jumps
where a damped joint's q̇_i changes sign; the torque is continuous there):

    T_q = P (K_n ∂(q_rest ⊖ q)/∂q + ∂u_l/∂q − diag(∂c_l/∂q ⊙ q̇)) + [(∂P/∂q_k) u]_k,
    (∂P/∂q_k) u = −dJ_kᵀ y − Jᵀ A⁻¹ (dJ_k W τ_n − J W dJ_kᵀ y),
    T_v = −P (B_n + c_l).

The projector is differentiated, not frozen, so the sensitivities stay exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.control.constants import (
    LIMIT_BAND,
    LIMIT_DAMPING_BAND,
    LIMIT_DAMPING_HOLD,
    NULL_REGULARISATION,
)
from ocr.control.gains import as_vector
from ocr.exceptions import GainError

__all__ = ["NULL_METRICS", "GravityTerm", "NullSpaceGains", "NullSpaceTerm", "bounded_joints"]

NULL_METRICS = ("identity", "inertia")
"""Metrics W of the null-space projector: the kinematic one, or M⁻¹ at the rest posture."""


@dataclass(frozen=True)
class NullSpaceGains:
    """Gains of the null-space posture and joint-limit terms.

    Attributes:
        stiffness: Posture stiffness K_n [N m/rad], of shape (n,), non-negative.
        damping: Posture damping B_n [N m s/rad], of shape (n,), non-negative (projected, so
            it does not resist task motion, unlike the PID's joint damping).
        limit_stiffness: Barrier stiffness k_l [N m/rad], of shape (n,), non-negative; acts
            only within ``limit_band`` of a bounded joint's limits.
        limit_band: Band β as a fraction of each joint's range, in (0, 0.5).
        limit_damping: Barrier damping c_l [N m s/rad], of shape (n,), non-negative: the
            damper c_l (δ/(2s) − 1) q̇ on a joint approaching its limit within half the band
            (held at c_l below a quarter of it), so that the barrier does not ring (module
            docstring).
        regularisation: ε / (trace(J W Jᵀ)/m) of the projector's A = J W Jᵀ + ε I, positive.
        metric: The projector's metric W: ``"identity"`` (kinematic, P = I − Jᵀ A⁻¹ J) or
            ``"inertia"`` (M⁻¹ at the rest posture: dynamically consistent there).
    """

    stiffness: np.ndarray
    damping: np.ndarray
    limit_stiffness: np.ndarray
    limit_damping: np.ndarray
    limit_band: float = LIMIT_BAND
    regularisation: float = NULL_REGULARISATION
    metric: str = "identity"

    @classmethod
    def create(cls, n: int, stiffness: ArrayLike, damping: ArrayLike,
               limit_stiffness: ArrayLike = 0.0, limit_band: float = LIMIT_BAND,
               regularisation: float = NULL_REGULARISATION, metric: str = "identity",
               limit_damping: ArrayLike = 0.0) -> NullSpaceGains:
        """Validated gains for an n-joint arm (scalars broadcast to every joint).

        Raises:
            GainError: wrong sizes, negative gains, a band outside (0, 0.5), ε <= 0 or an
                unknown metric.
        """
        if metric not in NULL_METRICS:
            raise GainError(f"null-space metric {metric!r} is not one of "
                            f"{', '.join(NULL_METRICS)}")
        band = float(as_vector(limit_band, 1, "limit_band", sign="positive")[0])
        if not band < 0.5:
            raise GainError(f"limit_band must be in (0, 0.5), got {band}")
        reg = float(as_vector(regularisation, 1, "regularisation", sign="positive")[0])
        return cls(as_vector(stiffness, n, "null_stiffness", sign="nonnegative"),
                   as_vector(damping, n, "null_damping", sign="nonnegative"),
                   as_vector(limit_stiffness, n, "limit_stiffness", sign="nonnegative"),
                   as_vector(limit_damping, n, "limit_damping", sign="nonnegative"),
                   band, reg, metric)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.stiffness.shape[0]


def bounded_joints(model: pin.Model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joints with finite position limits: (idx_q, idx_v, lower, upper).

    Continuous joints (nq ≠ nv) and joints whose range exceeds 4π (unbounded in practice)
    are left out.
    """
    iq, iv = [], []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != 1 or joint.nv != 1:
            continue
        lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
        if np.isfinite(lo) and np.isfinite(hi) and 0.0 < hi - lo <= 4.0 * np.pi:
            iq.append(joint.idx_q)
            iv.append(joint.idx_v)
    iq_a, iv_a = np.array(iq, dtype=int), np.array(iv, dtype=int)
    return iq_a, iv_a, model.lowerPositionLimit[iq_a].copy(), model.upperPositionLimit[iq_a].copy()


def inertia_metric(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """M⁻¹(q) scaled to a unit mean diagonal (dimensionless), symmetric, of shape (n, n)."""
    minv = pin.computeMinverse(model, model.createData(), q)
    minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio fills the upper triangle
    return minv / (float(np.trace(minv)) / minv.shape[0])


class GravityTerm:
    """τ = g(q) from the controller's model, with T_q = ∂g/∂q (tangent space), T_v = 0."""

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g(q) [N m] of shape (n,), ∂g/∂q [N m/rad] of shape (n, n))."""
        model, data = self.model, self.data
        dg = pin.computeGeneralizedGravityDerivatives(model, data, q).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        return g, dg


class NullSpaceTerm:
    """Posture and joint-limit torque projected on the null space of J, with T_q and T_v.

    Args:
        model: The controller's Pinocchio model.
        gains: Null-space gains.
        q_rest: Rest posture, of shape (nq,).
        jacobian_rest: Task Jacobian at the rest posture [m/rad], of shape (m, n): sets ε.
    """

    def __init__(self, model: pin.Model, gains: NullSpaceGains, q_rest: np.ndarray,
                 jacobian_rest: np.ndarray) -> None:
        if gains.n != model.nv:
            raise GainError(f"null-space gains are sized for n = {gains.n}; the arm has "
                            f"n = {model.nv}")
        self.model, self.gains = model, gains
        self._eye_m = np.eye(jacobian_rest.shape[0])
        self.set_rest(q_rest, jacobian_rest)
        self._eye_n = np.eye(model.nv)
        self._flat = model.nq == model.nv
        iq, iv, lo, hi = bounded_joints(model)
        keep = gains.limit_stiffness[iv] > 0
        self._iq, self._iv, self._lo, self._hi = iq[keep], iv[keep], lo[keep], hi[keep]
        self._band = gains.limit_band * (self._hi - self._lo)
        self._kl = gains.limit_stiffness[iv][keep]
        self._cl = gains.limit_damping[iv][keep]
        self._damped = bool(np.any(self._cl > 0))

    def set_rest(self, q_rest: np.ndarray, jacobian_rest: np.ndarray) -> None:
        """Set the rest posture (nq,), the metric W there and ε from the task Jacobian there
        (m, n)."""
        self.q_rest = np.asarray(q_rest, dtype=float).copy()
        self.metric = None if self.gains.metric == "identity" else inertia_metric(
            self.model, self.q_rest)
        m = jacobian_rest.shape[0]
        jw = jacobian_rest if self.metric is None else jacobian_rest @ self.metric
        scale = float(np.trace(jw @ jacobian_rest.T)) / m
        self.eps = self.gains.regularisation * max(scale, 1e-12)

    def projector(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, A⁻¹ J): the regularised null-space projector (n, n) and A⁻¹ J (m, n)."""
        jw = J if self.metric is None else J.dot(self.metric)
        a_inv_j = np.linalg.solve(jw.dot(J.T) + self.eps * self._eye_m, J)
        return self._eye_n - a_inv_j.T.dot(jw), a_inv_j

    def limit_torque(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Barrier torque u_l [N m] of shape (n,) and the diagonal of ∂u_l/∂q, of shape (n,)."""
        n = self.model.nv
        u, du = np.zeros(n), np.zeros(n)
        if self._iq.size:
            qs, band, k = q[self._iq], self._band, self._kl
            low, high = qs - self._lo, self._hi - qs  # margins s to each limit
            floor = 0.01 * band
            for s, sign in ((low, 1.0), (high, -1.0)):
                active = s < band
                if not active.any():
                    continue
                sc = np.maximum(s, floor)
                u[self._iv] += np.where(active, sign * k * (band**2 / sc - band), 0.0)
                du[self._iv] += np.where(active & (s > floor), -k * band**2 / sc**2, 0.0)
        return u, du

    def limit_damper(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The barrier's damping coefficients c_i = c_l,i (δ_d,i/s_i − 1) [N m s/rad] of the
        joints moving towards a limit within δ_d = :data:`~ocr.control.constants.LIMIT_DAMPING_BAND`
        δ of it (held for s_i < :data:`~ocr.control.constants.LIMIT_DAMPING_HOLD` δ_i; zero
        elsewhere, and for a joint moving away) and their derivatives ∂c_i/∂q_i, both of shape
        (n,); the damper's torque is −c ⊙ q̇ (continuous in q̇: zero on both sides of q̇_i = 0).

        Args:
            q: Configuration, of shape (nq,).
            v: Joint velocity [rad/s], of shape (n,).
        """
        n = self.model.nv
        c, dc = np.zeros(n), np.zeros(n)
        if self._damped:
            qs, vs, cl = q[self._iq], v[self._iv], self._cl
            band, hold = LIMIT_DAMPING_BAND * self._band, LIMIT_DAMPING_HOLD * self._band
            for s, sign in ((qs - self._lo, 1.0), (self._hi - qs, -1.0)):
                active = (s < band) & (sign * vs < 0.0)  # approaching this limit
                if not active.any():
                    continue
                sc = np.maximum(s, hold)
                c[self._iv] += np.where(active, cl * (band / sc - 1.0), 0.0)
                dc[self._iv] += np.where(active & (s > hold), -sign * cl * band / sc**2, 0.0)
        return c, dc

    def evaluate(self, q: np.ndarray, v: np.ndarray, J: np.ndarray, H: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(τ_n [N m] (n,), T_q = ∂τ_n/∂q (n, n), T_v = ∂τ_n/∂q̇ (n, n)) at one sample.

        Args:
            q: Configuration, of shape (nq,).
            v: Joint velocity [rad/s], of shape (n,).
            J: Task Jacobian at q [m/rad], of shape (m, n).
            H: Task Hessian ``H[c, k, i] = ∂J[i, c]/∂q_k`` at q, of shape (n, n, m).
        """
        g, metric = self.gains, self.metric
        proj, a_inv_j = self.projector(J)
        if self._flat:
            d = self.q_rest - q
            dd = -self._eye_n
        else:
            d = pin.difference(self.model, q, self.q_rest)
            dd = pin.dDifference(self.model, q, self.q_rest, pin.ARG0)
        u_l, du_l = self.limit_torque(q)
        c_l, dc_l = self.limit_damper(q, v)
        u = g.stiffness * d - (g.damping + c_l) * v + u_l
        tau_n = proj.dot(u)
        if metric is None:
            wu, w_tau, jw = u, tau_n, J
        else:
            wu, w_tau, jw = metric.dot(u), metric.dot(tau_n), J.dot(metric)
        y = a_inv_j.dot(wu)  # A⁻¹ J W u, (m,)
        hy = H @ y  # column k: dJ_kᵀ y, (n, n)
        h_tau = np.tensordot(w_tau, H, axes=(0, 0)).T  # [i, k] = (dJ_k W τ_n)_i, (m, n)
        dpu = -hy - a_inv_j.T.dot(h_tau - jw.dot(hy))  # A⁻¹ symmetric: Jᵀ A⁻¹ = (A⁻¹ J)ᵀ
        t_q = proj.dot(g.stiffness[:, None] * dd + np.diag(du_l - dc_l * v)) + dpu
        t_v = -proj * (g.damping + c_l)[None, :]
        return tau_n, t_q, t_v
