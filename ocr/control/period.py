"""One control period of the on-line optimal controller, as a function of values.

:func:`optimal_period` maps (parameters, optimiser state, measurement, target) to the torque to
hold, the period's signals and the next optimiser state. It is the whole method: the paper's
(5), (9)-(13) and every option beyond it, in one place for both update rules:

1. the task (:mod:`ocr.kinematics.tasks`, one kinematics pass): its error e and ė, J = −∂e/∂q,
   N = −∂ė/∂q and H = ∂J/∂q (a position task: e = x_d − x, ė = ẋ_d − J q̇, N = ∂(J q̇)/∂q);
2. the PID force F = K_p e + K_d ė + K_i z and
   τ_c = Jᵀ F − B q̇ [+ g(q)] [+ τ_n(q, q̇)]; τ = sat(τ_c + τ_o) with τ_o = E u, where the
   decision u is τ_o itself (gradient rule, E = I) or a task force F_o (Gauss-Newton rule,
   E = Jᵀ);
3. w = α e + ė, G = (α J + N) S_q + J S_v (so ∂w/∂u = −G), the cost I = ½ wᵀ K w and its
   gradient ∂I/∂u = −Gᵀ K w, K = W K_o W with W the task's metres per unit (I on a position
   task);
4. D = ∂τ/∂u at the sample, held over the period: Σ (E + T_q S_q + T_v S_v + Jᵀ K_i S_z),
   T_q = H·(F [+ F_o]) − Jᵀ (K_p J + K_d N) [+ ∂g/∂q] [+ ∂τ_n/∂q],
   T_v = −Jᵀ K_d J − B [+ ∂τ_n/∂q̇], Σ the unsaturated-joint mask (D = Σ E for the reduced
   ablation);
5. the period's update: z ← z + T_s e, S_z ← S_z − T_s J S_q, u by the rule
   (:mod:`ocr.control.updates`), and (S_q, S_v) advanced by the variational equation
   (:class:`ocr.control.sensitivity.SensitivityPropagator`).

With the gradient rule and no extra terms this is the paper's controller. The products use
``ndarray.dot`` (the hot path: half the dispatch cost of ``@``, the same BLAS calls).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ocr.control.base import AnyTarget, ControlSignals, check_finite, saturate
from ocr.control.constants import GUARD_INTEGRAL_TIME, MAX_TAU_O
from ocr.control.gains import OptimalGains, PIDGains, gain_rows, gain_times
from ocr.control.nullspace import GravityTerm, NullSpaceTerm
from ocr.control.pid import advance_integral, pid_force
from ocr.control.sensitivity import SensitivityPropagator
from ocr.control.updates import (
    GUARD_OFF,
    GUARD_TRIPPED,
    GaussNewtonGains,
    Guard,
    clamp_task_force,
    gauss_newton_step,
    guard_step,
    handback_step,
    tripped_guard,
)
from ocr.exceptions import DivergenceError
from ocr.kinematics.tasks import Task
from ocr.numerics import all_finite

__all__ = ["OptimiserParams", "OptimiserState", "Period", "Workspace", "optimal_period"]


@dataclass(frozen=True)
class OptimiserParams:
    """Everything a period depends on that stays fixed over a run.

    Attributes:
        pid: Cartesian PID gains of the stabilising part.
        optimal: K_o, α and γ of the optimal part.
        rule: ``"gradient"`` (decision τ_o) or ``"gauss-newton"`` (decision F_o).
        gauss_newton: Settings of the Gauss-Newton rule (unused by the gradient rule).
        sample_time: Control period T_s [s].
        tau_max: Per-joint torque bound [N m], of shape (n,).
        joint_damping: Joint damping B [N m s/rad] of the stabilising part, of shape (n,).
        sensitivity: ``"closed-loop"`` (D includes the feedback, as (13) requires) or
            ``"reduced"`` (D = Σ E, the bare robot's sensitivity; an ablation).
        clamp: Keep τ_o within the torque bound (Gauss-Newton: F_o scaled so that Jᵀ F_o is).
        freeze: Keep the decision constant while still integrating the sensitivities.
        max_tau_o: Runaway bound on |τ_o| [N m].
        weights: Metres per unit of each task axis (m,), or None when every axis is linear
            (:attr:`ocr.kinematics.tasks.Task.weights`): the cost is ½ (W w)ᵀ K_o (W w), so
            K_o weighs a rotation of θ rad like L θ m.
    """

    pid: PIDGains
    optimal: OptimalGains
    rule: str
    gauss_newton: GaussNewtonGains
    sample_time: float
    tau_max: np.ndarray
    joint_damping: np.ndarray
    sensitivity: str = "closed-loop"
    clamp: bool = True
    freeze: bool = False
    max_tau_o: float = MAX_TAU_O
    weights: np.ndarray | None = None
    step_scale: np.ndarray = field(init=False, repr=False)
    """Per-sample multiplier of the gradient rule's descent direction, of shape (n,)."""
    damped: bool = field(init=False, repr=False)
    """Whether B has a non-zero entry."""
    cost_weight: np.ndarray = field(init=False, repr=False)
    """K = W K_o W of the cost ½ wᵀ K w, of shape (m,)."""
    guarded: bool = field(init=False, repr=False)
    """Whether the Gauss-Newton guard watches the cost (its rule and ``guard`` on)."""
    guard_window: int = field(init=False, repr=False)
    """Samples per window of the guard."""
    guard_fast_window: int = field(init=False, repr=False)
    """Samples per fast window of the guard (0: none)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "step_scale", self.optimal.step_scale(self.sample_time))
        object.__setattr__(self, "damped", bool(np.any(self.joint_damping)))
        k = self.optimal.k_o if self.weights is None else self.optimal.k_o * self.weights**2
        object.__setattr__(self, "cost_weight", k)
        object.__setattr__(self, "guarded", self.task_force and self.gauss_newton.guard
                           and not self.freeze)
        object.__setattr__(self, "guard_window", self.gauss_newton.guard_window(self.sample_time))
        object.__setattr__(self, "guard_fast_window",
                           self.gauss_newton.guard_fast_window(self.sample_time))

    @property
    def n(self) -> int:
        """Number of joints (velocity coordinates)."""
        return self.tau_max.shape[0]

    @property
    def m(self) -> int:
        """Number of task axes."""
        return self.pid.m

    @property
    def task_force(self) -> bool:
        """Whether the decision is a task force F_o (the Gauss-Newton rule)."""
        return self.rule == "gauss-newton"

    @property
    def columns(self) -> int:
        """Size of the decision u: n (τ_o) or m (F_o)."""
        return self.m if self.task_force else self.n


class OptimiserState(NamedTuple):
    """The optimiser's state between two samples: a value, replaced by each period."""

    decision: np.ndarray
    """τ_o [N m] of shape (n,) (gradient rule) or F_o [N] of shape (m,) (Gauss-Newton)."""
    s_q: np.ndarray
    """S_q = ∂q/∂u, of shape (n, columns)."""
    s_v: np.ndarray
    """S_v = ∂q̇/∂u, of shape (n, columns)."""
    s_z: np.ndarray
    """S_z = ∂z/∂u of the PID's integral, of shape (m, columns)."""
    z: np.ndarray
    """Integral of the task error z [m s], of shape (m,)."""
    samples: int
    """Periods run since the start, or since the guard last gave the loop back to the optimiser
    (the Gauss-Newton ramp and the guard's windows count from there)."""
    guard: Guard = GUARD_OFF
    """The Gauss-Newton guard's state (:func:`ocr.control.updates.guard_step`)."""

    @classmethod
    def initial(cls, params: OptimiserParams, decision: np.ndarray | None = None
                ) -> OptimiserState:
        """The state at the start of a run: zero sensitivities and integral, u = ``decision``
        (default zero)."""
        n, m, c = params.n, params.m, params.columns
        u = np.zeros(c) if decision is None else np.array(decision, dtype=float)
        return cls(u, np.zeros((n, c)), np.zeros((n, c)), np.zeros((m, c)), np.zeros(m), 0)


@dataclass
class Workspace:
    """The evaluators a period calls, each with its own preallocated Pinocchio data.

    Attributes:
        task: The task on the controller's model (error, J, N, H).
        propagator: Integrates (S_q, S_v) over a period.
        gravity: Gravity feed-forward g(q) with ∂g/∂q, or None.
        null: Null-space posture and limit terms with their derivatives, or None.
    """

    task: Task
    propagator: SensitivityPropagator
    gravity: GravityTerm | None = None
    null: NullSpaceTerm | None = None
    eye: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.eye = np.eye(self.task.model.nv)


class Period(NamedTuple):
    """What one period produced."""

    tau: np.ndarray
    """Torque to hold over the period [N m], of shape (n,)."""
    signals: ControlSignals
    """The sample's signals, for logging."""
    state: OptimiserState
    """The optimiser's state at the next sample."""
    gradient: np.ndarray
    """∂I/∂u at the sample, of shape (columns,)."""


def advice(params: OptimiserParams, work: Workspace) -> str:
    """What to try when the loop diverges, in the controller's own knobs."""
    if not params.task_force:
        return "lower gamma (or check its units), or the PID gains"
    text = "raise time_constant (the optimiser's T_c, e.g. x4)"
    if work.null is not None:
        text += ", lower null_damping and null_stiffness on the light joints"
    return text + ", or lower the PID gains; `ocr verify` checks the sensitivities"


def optimal_period(p: OptimiserParams, work: Workspace, state: OptimiserState, t: float,
                   q: np.ndarray, v: np.ndarray, target: AnyTarget) -> Period:
    """One period: the torque to hold over [t, t + T_s) and the optimiser's next state.

    Args:
        p: The fixed parameters.
        work: The evaluators (their Pinocchio data are scratch, not state).
        state: The optimiser's state at the sample.
        t: Sample time [s] (for messages and the Gauss-Newton ramp's start).
        q: Measured configuration, of shape (nq,).
        v: Measured joint velocity, of shape (n,).
        target: Desired task motion at t.

    Raises:
        DivergenceError: a non-finite torque or sensitivity, or |τ_o| past ``max_tau_o``.
    """
    ks = work.task.evaluate(q, v, target)
    J, N = ks.J, ks.N
    JT = J.T
    e, edot = ks.e, ks.edot
    g = p.pid
    force = pid_force(g, e, edot, state.z)
    tau_c = JT.dot(force)
    kd_j = gain_rows(g.kd, J)
    t_q = -JT.dot(gain_rows(g.kp, J) + gain_rows(g.kd, N))
    t_v = (-JT).dot(kd_j)
    if p.damped:
        tau_c = tau_c - p.joint_damping * v
        t_v.reshape(-1)[::p.n + 1] -= p.joint_damping  # t_v - diag(B)
    if work.gravity is not None:
        grav, dgrav = work.gravity.evaluate(q)
        tau_c, t_q = tau_c + grav, t_q + dgrav
    if work.null is not None:
        tau_n, tq_n, tv_n = work.null.evaluate(q, v, J, ks.H)
        if state.guard[-1]:  # handed back: the null-space terms fade out (_handed_back)
            tau_n = _faded_null(p, work.null, state.guard[0], tau_n, q, v, J)
        tau_c, t_q, t_v = tau_c + tau_n, t_q + tq_n, t_v + tv_n
    if p.task_force:
        f_o = state.decision
        tau_o, direct = JT.dot(f_o), JT
        t_q += ks.H @ (force + f_o)
    else:
        tau_o, direct = state.decision, work.eye
        t_q += ks.H @ force
    tau, saturated = saturate(tau_c + tau_o, p.tau_max)
    s_q, s_v, s_z = state.s_q, state.s_v, state.s_z
    if not all_finite(tau, tau_o, s_q, s_v):
        check_finite(t, advice(p, work), tau=tau, tau_o=tau_o, S_q=s_q, S_v=s_v)

    o = p.optimal
    w = o.alpha * e + edot
    kw = p.cost_weight * w
    dw = (o.alpha[:, None] * J + N).dot(s_q) + J.dot(s_v)  # G = -∂w/∂u, (m, columns)
    gradient = -(dw.T.dot(kw))
    signals = ControlSignals(e, edot, force, tau_c, tau_o.copy(), tau, saturated,
                             0.5 * float(w.dot(kw)))
    if p.sensitivity == "closed-loop":
        d = direct + t_q.dot(s_q) + t_v.dot(s_v) + JT.dot(gain_rows(g.ki, s_z))
    else:
        d = direct.copy()
    if True in saturated.tolist():  # (a Python scan: cheaper than the masked assignment)
        d[saturated] = 0.0

    ts = p.sample_time
    z, free = advance_integral(state.z, e, ts, g.integral_limit)
    s_z1 = s_z - ts * J.dot(s_q)
    if free is not None:
        s_z1[~free] = 0.0
    guard = state.guard
    if p.guarded and guard[-1]:  # handed back: kept while it helps
        if p.gauss_newton.rearm:
            guard, rearm = handback_step(guard, signals.cost, p.guard_window,
                                         True in saturated.tolist())
            if rearm:
                return _rearmed(state, tau, signals, z, guard, gradient)
        return _handed_back(p, state, tau, signals, z, guard, gradient, J)
    if p.guarded:
        guard = guard_step(guard, signals.cost, state.samples, p.guard_window,
                           p.guard_fast_window)
        if guard[-1]:
            return _handed_back(p, state, tau, signals, z, tripped_guard(guard), gradient, J)
    decision = state.decision if p.freeze else _update(p, state, t, J, dw, w, gradient, work)
    s_q1, s_v1 = work.propagator.step(q, v, tau, s_q, s_v, d, ts)
    if p.guarded and not all_finite(decision, s_q1, s_v1):  # the sensitivities overflowed
        return _handed_back(p, state, tau, signals, z, GUARD_TRIPPED, gradient, J)
    return Period(tau, signals, OptimiserState(decision, s_q1, s_v1, s_z1, z, state.samples + 1,
                                               guard), gradient)


def _handed_back(p: OptimiserParams, state: OptimiserState, tau: np.ndarray,
                 signals: ControlSignals, z: np.ndarray, guard: Guard, gradient: np.ndarray,
                 J: np.ndarray) -> Period:
    """The period once the guard has tripped: a bumpless transfer to the PID with gravity.

    The optimiser takes no more steps; its force relaxes to zero with the time constant T_c
    while an integral K_i z of the error, started from zero at the trip, takes over the steady
    state: F_o ← d (F_o − K_i z) + K_i z', d = 1 − T_s/T_c, K_i = K_p / GUARD_INTEGRAL_TIME
    (the default PID's integral). The null-space torque fades with the same d (its share, the
    tripped guard's first entry, is d^k k samples after the trip), all of it or only the
    posture spring (:func:`_faded_null`). The sensitivities, no longer used, are zero.
    """
    ki = p.pid.kp / GUARD_INTEGRAL_TIME
    decay = 1.0 - p.sample_time / p.gauss_newton.time_constant
    if state.guard[-1]:
        force = decay * (state.decision - gain_times(ki, state.z)) + gain_times(ki, z)
    else:  # the tripping sample: the integral starts from zero
        force, z = decay * state.decision, np.zeros_like(z)
    if p.clamp:
        force = clamp_task_force(force, J, p.tau_max)
    zero = np.zeros_like(state.s_q)
    if state.guard[-1]:  # the null-space share fades (a tripping guard starts it at 1)
        guard = (decay * guard[0], *guard[1:])
    return Period(tau, signals, OptimiserState(force, zero, zero.copy(), np.zeros_like(state.s_z),
                                               z, state.samples + 1, guard), gradient)


def _rearmed(state: OptimiserState, tau: np.ndarray, signals: ControlSignals, z: np.ndarray,
             guard: Guard, gradient: np.ndarray) -> Period:
    """The period at which the guard gives the loop back to the optimiser
    (:func:`ocr.control.updates.handback_step`): this sample's torque is the hand-back's, and
    the optimiser goes on from the force the hand-back reached (bumpless), with its
    sensitivities started afresh from zero, the null-space terms whole again, and its sample
    count restarted, so that the step's rate ramps up again while S is small (a full-rate step
    on the near-zero S of saturated joints points wherever rounding puts it)."""
    zero = np.zeros_like(state.s_q)
    return Period(tau, signals, OptimiserState(state.decision, zero, zero.copy(),
                                               np.zeros_like(state.s_z), z, 0, guard), gradient)


def _faded_null(p: OptimiserParams, null: NullSpaceTerm, share: float, tau_n: np.ndarray,
                q: np.ndarray, v: np.ndarray, J: np.ndarray) -> np.ndarray:
    """The null-space torque after the hand-back: ``share`` of it (``handback = "pid"``), or
    the limit barrier and the dampers P (u_l − (B_n + c_l) q̇) in full and ``share`` of the posture
    spring (``"barrier"``), or all of it (``"nullspace"``)."""
    handback = p.gauss_newton.handback
    if handback == "nullspace":
        return tau_n
    if handback == "pid":
        return share * tau_n
    kept = null.limit_torque(q)[0] - (null.gains.damping + null.limit_damper(q, v)[0]) * v
    return share * tau_n + (1.0 - share) * null.projector(J)[0].dot(kept)


def _update(p: OptimiserParams, state: OptimiserState, t: float, J: np.ndarray,
            dw: np.ndarray, w: np.ndarray, gradient: np.ndarray, work: Workspace) -> np.ndarray:
    """The decision at the next sample (either rule), clamped, checked for runaway."""
    bound = p.tau_max
    if p.task_force:
        ts = p.sample_time
        eta = p.gauss_newton.rate(state.samples * ts, ts)
        decision = state.decision + gauss_newton_step(dw, w, p.optimal.k_o, eta,
                                                      p.gauss_newton.damping, p.weights)
        if p.clamp:
            decision = clamp_task_force(decision, J, bound)
        tau_o = J.T.dot(decision)
    else:
        decision = tau_o = state.decision - p.step_scale * gradient
        if p.clamp:
            decision = tau_o = np.minimum(np.maximum(tau_o, -bound), bound)  # np.clip
    if np.abs(tau_o).max() > p.max_tau_o:
        raise DivergenceError(
            f"tau_o exceeded {p.max_tau_o:g} N m at t = {t:.4f} s: the optimiser ran away; "
            f"{advice(p, work)}")
    return decision
