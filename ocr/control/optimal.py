"""The paper's controller: Cartesian PID plus an on-line optimal part τ_o, (5) and (9)-(13).

At each sample k, from the measured (q, v) and the target:

1. task kinematics x, J, N = ∂(J q̇)/∂q and the Hessian (one kinematics pass);
2. errors e, ė, the PID force F and τ = sat(Jᵀ F + τ_o);
3. w = α e + ė, G = (α J + N) S_q + J S_v (so ∂w/∂τ_o = -G), the cost I = ½ wᵀ K_o w and its
   gradient ∂I/∂τ_o = -wᵀ K_o G;
4. the period's update: τ_o ← τ_o + s ⊙ (Gᵀ K_o w) with s = γ T_s (flow reading) or γ
   (per-sample reading); z ← z + T_s e; S_z ← S_z - T_s J S_q; and (S_q, S_v) advanced by the
   variational equation with D = Σ (I + T_q S_q + T_v S_v + Jᵀ K_i S_z), held over the period,
   T_q = ∂(Jᵀ F)/∂q - Jᵀ (K_p J + K_d N), T_v = -Jᵀ K_d J - B (B the optional joint damping),
   Σ the unsaturated-joint mask.

No desired joint values are formed and no Jacobian is inverted. Options beyond the paper
(gravity feed-forward, null-space posture and limit terms, the Gauss-Newton rule on a task force
F_o with τ_o = Jᵀ F_o) run :meth:`OnlineOptimalController._step_extended`, which adds each term's
derivative to D (docs/method.md); without them the step below is the paper's, unchanged.

The step is the hot path of every experiment (docs/performance.md): products use
``ndarray.dot`` (the same BLAS calls as ``@``, half its dispatch cost), and the finiteness and
saturation tests run on Python floats; the arithmetic and its order are those of the formulas
above, so the results are bit for bit those of the direct implementation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.control.base import ControlSignals, Target, check_finite, check_posture
from ocr.control.gains import OptimalGains, PIDGains
from ocr.control.nullspace import GravityTerm, NullSpaceGains, NullSpaceTerm
from ocr.control.pid import CartesianPID
from ocr.control.sensitivity import SensitivityPropagator
from ocr.control.updates import UPDATE_RULES, GaussNewtonGains, gauss_newton_step
from ocr.exceptions import DivergenceError, GainError
from ocr.numerics import all_finite
from ocr.robots.model import RobotModel

__all__ = ["SENSITIVITY_MODELS", "OnlineOptimalController"]

SENSITIVITY_MODELS = ("closed-loop", "reduced")


class OnlineOptimalController(CartesianPID):
    """PID + on-line optimal control with closed-loop sensitivities.

    With the defaults (``update="gradient"``, no gravity feed-forward, no null-space term) this
    is the paper's controller, arithmetically unchanged. The options of :mod:`ocr.control.updates`
    and :mod:`ocr.control.nullspace` run the extended step (:meth:`_step_extended`), whose D
    includes every added term (docs/method.md).

    Args:
        robot: The arm and its task.
        pid: Cartesian PID gains.
        optimal: Gains K_o, α, γ of the optimal part.
        joint_damping: Joint damping B [N m s/rad] of the stabilising part (see CartesianPID).
        sample_time: Control period T_s [s].
        torque_limit: Per-joint bound [N m]; default the model's effort limits.
        model: The controller's own Pinocchio model (default ``robot.model``).
        sensitivity: ``"closed-loop"`` (D includes the PID feedback, as (13) requires) or
            ``"reduced"`` (D = Σ, the bare robot's sensitivity; an ablation).
        scheme: ``"rk4"`` (analytic) or ``"finite-difference"`` (reference, slow).
        substeps: RK4 steps of the sensitivity integration per period.
        freeze: Keep τ_o constant (γ ignored) while still integrating sensitivities; with
            ``tau_o0`` this is the finite-difference check of S.
        tau_o0: Initial τ_o [N m], of shape (n,); default zero.
        max_tau_o: Runaway bound on |τ_o| [N m]: exceeding it stops the run with an error.
        clamp_tau_o: Keep each τ_o within the joint's torque bound (the part beyond it could
            never be applied, and would wind up while the joint saturates). The paper's τ_o
            stays far inside its 3.5 N m bound, so this does not change its experiment.
            With ``"gauss-newton"`` F_o is scaled down so that |Jᵀ F_o| stays within the bound.
        update: ``"gradient"`` (the paper's step on a joint-torque τ_o, with γ) or
            ``"gauss-newton"`` (a damped Gauss-Newton step on a task force F_o, τ_o = Jᵀ F_o;
            γ is ignored). See :mod:`ocr.control.updates`.
        gauss_newton: Settings of the Gauss-Newton rule (default :class:`GaussNewtonGains`).
        gravity_feedforward: Add g(q) of the controller's model to τ_c, with ∂g/∂q in D.
        nullspace: Null-space posture and joint-limit gains, or None (off).
        q_rest: Rest posture of the null-space term, of shape (nq,); default the start posture
            (the q given to :meth:`reset`, the robot's home before the first reset).
        force_o0: Initial F_o [N] of the Gauss-Newton rule, of shape (m,); default zero (with
            ``freeze`` this is the finite-difference check of S = ∂(q, q̇)/∂F_o).
        name: Name in logs and tables (default ``"pid+oc"``).
    """

    name = "pid+oc"

    def __init__(self, robot: RobotModel, pid: PIDGains, optimal: OptimalGains,
                 sample_time: float = 1e-3, torque_limit: float | np.ndarray | None = None,
                 model: pin.Model | None = None,
                 sensitivity: str = "closed-loop", scheme: str = "rk4", substeps: int = 1,
                 freeze: bool = False, tau_o0: np.ndarray | None = None,
                 max_tau_o: float = 1e4, clamp_tau_o: bool = True,
                 joint_damping: float | np.ndarray = 0.0, update: str = "gradient",
                 gauss_newton: GaussNewtonGains | None = None,
                 gravity_feedforward: bool = False, nullspace: NullSpaceGains | None = None,
                 q_rest: np.ndarray | None = None, force_o0: np.ndarray | None = None,
                 name: str | None = None) -> None:
        if optimal.k_o.shape != (robot.m,) or optimal.gamma.shape != (robot.nv,):
            raise GainError(f"optimal gains are sized for m = {optimal.k_o.size}, "
                            f"n = {optimal.gamma.size}; the arm has m = {robot.m}, "
                            f"n = {robot.nv}")
        if sensitivity not in SENSITIVITY_MODELS:
            raise GainError(f"sensitivity {sensitivity!r} is not one of "
                            f"{', '.join(SENSITIVITY_MODELS)}")
        if update not in UPDATE_RULES:
            raise GainError(f"update {update!r} is not one of {', '.join(UPDATE_RULES)}")
        self.optimal = optimal
        self.update = update
        self.gauss_newton = gauss_newton or GaussNewtonGains()
        self.sensitivity = sensitivity
        self.freeze = freeze
        self.max_tau_o = float(max_tau_o)
        self.clamp_tau_o = clamp_tau_o
        self._tau_o0 = None if tau_o0 is None else np.asarray(tau_o0, dtype=float).copy()
        super().__init__(robot, pid, sample_time, torque_limit, model,
                         joint_damping=joint_damping, name=name)
        self.propagator = SensitivityPropagator(self.model, scheme, substeps)
        self._step = optimal.step_scale(self.sample_time)  # per-sample multiplier, (n,)
        self._eye = np.eye(self.n)
        self._gn = update == "gauss-newton"
        self.gauss_newton.rate(0.0, self.sample_time)  # refuses T_c < T_s
        self._gravity = GravityTerm(self.model) if gravity_feedforward else None
        self._null = None
        if nullspace is not None:
            rest = check_posture(q_rest, robot, self.model)
            self._null = NullSpaceTerm(self.model, nullspace, rest, self.kin.jacobian(rest))
        self._rest_from_start = q_rest is None
        self._extended = self._gn or self._gravity is not None or self._null is not None
        if force_o0 is not None and np.shape(force_o0) != (self.m,):
            raise GainError(f"force_o0 needs {self.m} values, got shape {np.shape(force_o0)}")
        self._force_o0 = None if force_o0 is None else np.asarray(force_o0, float).copy()
        self.reset()

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        super().reset(q, v)
        n, m = self.n, self.m
        self._tau_o = np.zeros(n) if self._tau_o0 is None else self._tau_o0.copy()
        self.s_q = np.zeros((n, n))
        self.s_v = np.zeros((n, n))
        self.s_z = np.zeros((m, n))
        self.gradient = np.zeros(n)
        self.sample_sensitivities = (self.s_q, self.s_v, self.s_z)
        """(S_q, S_v, S_z) at the last sample, before the period's update; with the
        Gauss-Newton rule they are ∂/∂F_o, of shapes (n, m), (n, m), (m, m)."""
        self._samples = 0
        if getattr(self, "_null", None) is not None and self._rest_from_start and q is not None:
            rest = check_posture(q, self.robot, self.model)
            self._null.set_rest(rest, self.kin.jacobian(rest))
        if getattr(self, "_gn", False):
            self._force_o = np.zeros(m) if self._force_o0 is None else self._force_o0.copy()
            self.s_z = np.zeros((m, m))  # S_q, S_v are kept (n, n), their last n - m columns 0
            self.gradient = np.zeros(m)

    @property
    def force_o(self) -> np.ndarray:
        """Task force F_o [N] of the Gauss-Newton rule, of shape (m,)."""
        return self._force_o

    @property
    def tau_o(self) -> np.ndarray:
        """Current optimal torque τ_o [N m], of shape (n,) (with the Gauss-Newton rule, Jᵀ F_o
        at the last sample)."""
        if self._gn:
            return self._signals.tau_o if self._signals is not None else np.zeros(self.n)
        return self._tau_o

    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: Target) -> np.ndarray:
        if self._extended:
            return self._step_extended(t, q, v, target)
        state = self.kin.compute(q, v)
        e, edot, force, tau_pid = self._law(q, v, target, state.x, state.xdot, state.J)
        tau_o, s_q, s_v, s_z = self._tau_o, self.s_q, self.s_v, self.s_z
        tau, saturated = self._saturate(tau_pid + tau_o)
        if not all_finite(tau, tau_o, s_q, s_v):
            check_finite(t, "lower gamma (or check its units), or the PID gains",
                         tau=tau, tau_o=tau_o, S_q=s_q, S_v=s_v)
        self.sample_sensitivities = (s_q, s_v, s_z)

        g, gains = self.optimal, self.gains
        J, N = state.J, state.N
        JT = J.T
        alpha = g.alpha
        w = alpha * e + edot
        kw = g.k_o * w
        dw = (alpha[:, None] * J + N).dot(s_q) + J.dot(s_v)  # = -∂w/∂τ_o, (m, n)
        gradient = self.gradient = -(dw.T.dot(kw))  # ∂I/∂τ_o
        cost = 0.5 * float(w.dot(kw))
        self._signals = ControlSignals(state.x, e, edot, force, tau_pid, tau_o.copy(), tau,
                                       saturated, cost)

        # D = ∂τ/∂τ_o at this sample, held over the period.
        if self.sensitivity == "closed-loop":
            kd = gains.kd[:, None]
            t_q = state.H @ force - JT.dot(gains.kp[:, None] * J + kd * N)
            t_v = (-JT).dot(kd * J)
            if self._damped:
                t_v.reshape(-1)[::self.n + 1] -= self.joint_damping  # t_v - diag(B)
            d = self._eye + t_q.dot(s_q) + t_v.dot(s_v) + JT.dot(gains.ki[:, None] * s_z)
        else:
            d = self._eye.copy()
        if True in saturated.tolist():  # (a Python scan: cheaper than the masked assignment)
            d[saturated] = 0.0

        # Advance the period: integral, its sensitivity, τ_o, then S_q and S_v.
        self._advance_integral_states(e, J, s_z, s_q)
        ts = self.sample_time
        if not self.freeze:
            tau_o = tau_o - self._step * gradient
            if self.clamp_tau_o:
                bound = self.tau_max
                tau_o = np.minimum(np.maximum(tau_o, -bound), bound)  # np.clip
            self._tau_o = tau_o
            if np.abs(tau_o).max() > self.max_tau_o:
                raise DivergenceError(
                    f"tau_o exceeded {self.max_tau_o:g} N m at t = {t:.4f} s: the gradient "
                    "flow ran away; lower gamma (or check its units)"
                )
        self.s_q, self.s_v = self.propagator.step(q, v, tau, s_q, s_v, d, ts)
        return tau

    def _step_extended(self, t: float, q: np.ndarray, v: np.ndarray, target: Target
                       ) -> np.ndarray:
        """The step with gravity feed-forward, null-space terms and/or the Gauss-Newton rule.

        τ = sat(τ_c + τ_o), τ_c = Jᵀ F_PID − B q̇ [+ g(q)] [+ τ_n]; τ_o the joint-torque state
        (gradient rule) or Jᵀ F_o (Gauss-Newton rule). D = ∂τ/∂(state) at fixed state:
        Σ (E + T_q S_q + T_v S_v + Jᵀ K_i S_z) with E = I or Jᵀ, T_q = H·(F_PID [+ F_o])
        − Jᵀ (K_p J + K_d N) [+ ∂g/∂q] [+ ∂τ_n/∂q], T_v = −Jᵀ K_d J − B [+ ∂τ_n/∂q̇].
        """
        state = self.kin.compute(q, v)
        J, N = state.J, state.N
        JT = J.T
        e, edot, force, tau_c = self._law(q, v, target, state.x, state.xdot, J)
        gains, g = self.gains, self.optimal
        kd = gains.kd[:, None]
        t_q = -JT.dot(gains.kp[:, None] * J + kd * N)
        t_v = (-JT).dot(kd * J)
        if self._damped:
            t_v.reshape(-1)[::self.n + 1] -= self.joint_damping
        if self._gravity is not None:
            grav, dgrav = self._gravity.evaluate(q)
            tau_c, t_q = tau_c + grav, t_q + dgrav
        if self._null is not None:
            tau_n, tq_n, tv_n = self._null.evaluate(q, v, J, state.H)
            tau_c, t_q, t_v = tau_c + tau_n, t_q + tq_n, t_v + tv_n
        if self._gn:
            cols, f_o = self.m, self._force_o
            tau_o, direct = JT.dot(f_o), JT
            t_q += state.H @ (force + f_o)
        else:
            cols, tau_o, direct = self.n, self._tau_o, self._eye
            t_q += state.H @ force
        tau, saturated = self._saturate(tau_c + tau_o)
        s_q, s_v = self.s_q[:, :cols], self.s_v[:, :cols]
        s_z = self.s_z
        if not all_finite(tau, tau_o, self.s_q, self.s_v):
            check_finite(t, self._advice(), tau=tau, tau_o=tau_o, S_q=self.s_q, S_v=self.s_v)
        self.sample_sensitivities = (s_q, s_v, s_z)

        alpha = g.alpha
        w = alpha * e + edot
        kw = g.k_o * w
        dw = (alpha[:, None] * J + N).dot(s_q) + J.dot(s_v)  # = -∂w/∂(state), (m, cols)
        gradient = self.gradient = -(dw.T.dot(kw))
        self._signals = ControlSignals(state.x, e, edot, force, tau_c, tau_o.copy(), tau,
                                       saturated, 0.5 * float(w.dot(kw)))
        if self.sensitivity == "closed-loop":
            d = direct + t_q.dot(s_q) + t_v.dot(s_v) + JT.dot(gains.ki[:, None] * s_z)
        else:
            d = direct.copy()
        d[saturated] = 0.0

        self._advance_integral_states(e, J, s_z, s_q)
        ts = self.sample_time
        if not self.freeze:
            self._update(t, J, dw, w, gradient)
        if cols < self.n:
            d = np.hstack([d, np.zeros((self.n, self.n - cols))])
        self.s_q, self.s_v = self.propagator.step(q, v, tau, self.s_q, self.s_v, d, ts)
        self._samples += 1
        return tau

    def _advice(self) -> str:
        """What to try when the extended loop diverges, in this controller's own knobs."""
        if not self._gn:
            return "lower gamma (or check its units), or the PID gains"
        text = "raise time_constant (the optimiser's T_c, e.g. x4)"
        if self._null is not None:
            text += ", lower null_damping and null_stiffness on the light joints"
        return text + ", or lower the PID gains; `ocr verify` checks the sensitivities"

    def _advance_integral_states(self, e: np.ndarray, J: np.ndarray, s_z: np.ndarray,
                                 s_q: np.ndarray) -> None:
        """z ← z + T_s e and its sensitivity S_z ← S_z − T_s J S_q (zero on clamped axes)."""
        free = self._advance_integral(e)
        s_z = self.s_z = s_z - self.sample_time * J.dot(s_q)
        if free is not None:
            s_z[~free] = 0.0

    def _update(self, t: float, J: np.ndarray, dw: np.ndarray, w: np.ndarray,
                gradient: np.ndarray) -> None:
        """Advance the optimiser's state by one period (either rule), clamp, check runaway."""
        bound = self.tau_max
        if self._gn:
            eta = self.gauss_newton.rate(self._samples * self.sample_time, self.sample_time)
            f_o = self._force_o + gauss_newton_step(dw, w, self.optimal.k_o, eta,
                                                    self.gauss_newton.damping)
            tau_o = J.T.dot(f_o)
            if self.clamp_tau_o:
                ratio = float(np.max(np.abs(tau_o) / bound))
                if ratio > 1.0:
                    f_o, tau_o = f_o / ratio, tau_o / ratio
            self._force_o = f_o
        else:
            tau_o = self._tau_o - self._step * gradient
            if self.clamp_tau_o:
                tau_o = np.minimum(np.maximum(tau_o, -bound), bound)
            self._tau_o = tau_o
        if np.abs(tau_o).max() > self.max_tau_o:
            raise DivergenceError(
                f"tau_o exceeded {self.max_tau_o:g} N m at t = {t:.4f} s: the optimiser ran "
                f"away; {self._advice()}"
            )
