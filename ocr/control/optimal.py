"""The paper's controller: Cartesian PID plus an on-line optimal part τ_o, (5) and (9)-(13).

:class:`OnlineOptimalController` validates its gains and options, builds the period's fixed
parameters (:class:`ocr.control.period.OptimiserParams`) and evaluators once, and holds the
optimiser's state (:class:`ocr.control.period.OptimiserState`) between samples; each
:meth:`~OnlineOptimalController.step` is one call of :func:`ocr.control.period.optimal_period`,
the same function for both update rules and every option (gravity feed-forward, null-space
posture and limit terms). No desired joint values are formed and no Jacobian is inverted.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.backend import loaded_module, requested, resolve
from ocr.control.base import AnyTarget, Controller, check_posture, task_jacobian
from ocr.control.compiled import CompiledPeriod, unsupported
from ocr.control.constants import MAX_TAU_O, SAMPLE_TIME
from ocr.control.gains import OptimalGains, PIDGains, as_vector
from ocr.control.nullspace import GravityTerm, NullSpaceGains, NullSpaceTerm
from ocr.control.period import OptimiserParams, OptimiserState, Workspace, optimal_period
from ocr.control.pid import check_pid_size
from ocr.control.sensitivity import SensitivityPropagator
from ocr.control.updates import GUARD_OFF, UPDATE_RULES, GaussNewtonGains, Guard
from ocr.exceptions import BackendError, GainError
from ocr.kinematics.tasks import Task
from ocr.robots.model import RobotModel

__all__ = ["SENSITIVITY_MODELS", "OnlineOptimalController"]

SENSITIVITY_MODELS = ("closed-loop", "reduced")


class OnlineOptimalController(Controller):
    """PID + on-line optimal control with closed-loop sensitivities.

    With the defaults (``update="gradient"``, no gravity feed-forward, no null-space term) this
    is the paper's controller. The options of :mod:`ocr.control.updates` and
    :mod:`ocr.control.nullspace` add their terms to the same period, D included (docs/method.md).

    Args:
        robot: The arm and its task.
        pid: Cartesian PID gains.
        optimal: Gains K_o, α, γ of the optimal part.
        joint_damping: Joint damping B [N m s/rad] of the stabilising part (see CartesianPID),
            scalar or (n,).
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
        task: The task (default the robot's position task): the errors, J, N and H of the
            period come from it, so every derivative above holds for any task.
        backend: ``"auto"`` (the compiled period when the extension is available and supports
            the configuration, :mod:`ocr.control.compiled`), ``"python"`` or ``"compiled"`` (a
            :class:`~ocr.exceptions.BackendError` when it is unavailable or the configuration
            is not compiled); ``OCR_BACKEND`` in the environment overrides it.

    Attributes:
        backend: The backend that runs :meth:`step`, ``"compiled"`` or ``"python"``.
        backend_note: Why ``"auto"`` runs the Python period although the extension is there
            (the configuration is not compiled), or empty.
    """

    name = "pid+oc"

    def __init__(self, robot: RobotModel, pid: PIDGains, optimal: OptimalGains,
                 sample_time: float = SAMPLE_TIME, torque_limit: ArrayLike | None = None,
                 model: pin.Model | None = None,
                 sensitivity: str = "closed-loop", scheme: str = "rk4", substeps: int = 1,
                 freeze: bool = False, tau_o0: np.ndarray | None = None,
                 max_tau_o: float = MAX_TAU_O, clamp_tau_o: bool = True,
                 joint_damping: float | np.ndarray = 0.0, update: str = "gradient",
                 gauss_newton: GaussNewtonGains | None = None,
                 gravity_feedforward: bool = False, nullspace: NullSpaceGains | None = None,
                 q_rest: np.ndarray | None = None, force_o0: np.ndarray | None = None,
                 name: str | None = None, task: Task | None = None,
                 backend: str = "auto") -> None:
        if sensitivity not in SENSITIVITY_MODELS:
            raise GainError(f"sensitivity {sensitivity!r} is not one of "
                            f"{', '.join(SENSITIVITY_MODELS)}")
        if update not in UPDATE_RULES:
            raise GainError(f"update {update!r} is not one of {', '.join(UPDATE_RULES)}")
        super().__init__(robot, sample_time, torque_limit, model, name, task)
        check_pid_size(pid, self.task)
        if optimal.k_o.shape != (self.m,) or optimal.gamma.shape != (robot.nv,):
            raise GainError(f"optimal gains are sized for m = {optimal.k_o.size}, "
                            f"n = {optimal.gamma.size}; the task has m = {self.m}, the arm "
                            f"n = {robot.nv}")
        self.gains = pid
        self.optimal = optimal
        self.update = update
        self.gauss_newton = gauss_newton or GaussNewtonGains()
        self.gauss_newton.rate(0.0, self.sample_time)  # refuses T_c < T_s
        self.sensitivity = sensitivity
        self.freeze = freeze
        self.clamp_tau_o = clamp_tau_o
        self.joint_damping = as_vector(joint_damping, robot.nv, "joint_damping",
                                       sign="nonnegative")
        self.params = OptimiserParams(
            pid, optimal, update, self.gauss_newton, self.sample_time, self.tau_max,
            self.joint_damping, sensitivity, clamp_tau_o, freeze, float(max_tau_o),
            None if "rad" not in self.task.units else self.task.weights)
        """The period's fixed parameters."""
        cols = self.params.columns
        start = tau_o0 if update == "gradient" else force_o0
        label = "tau_o0" if update == "gradient" else "force_o0"
        if start is not None and np.shape(start) != (cols,):
            raise GainError(f"{label} needs {cols} values, got shape {np.shape(start)}")
        self._start = None if start is None else np.asarray(start, dtype=float).copy()
        null = None
        if nullspace is not None:
            rest = check_posture(q_rest, robot, self.model)
            null = NullSpaceTerm(self.model, nullspace, rest, task_jacobian(self.task, rest))
        self.workspace = Workspace(
            self.task, SensitivityPropagator(self.model, scheme, substeps, columns=cols),
            GravityTerm(self.model) if gravity_feedforward else None, null)
        """The evaluators of the period (the task, sensitivities, gravity, null space)."""
        self._rest_from_start = q_rest is None
        self._state: OptimiserState | None = None  # None: held packed by the compiled period
        self._sample_state: OptimiserState | None = None
        self._samples, self._guard = 0, GUARD_OFF  # the packed state's sample count and guard
        self.state = OptimiserState.initial(self.params, self._start)
        """The optimiser's state at the next sample."""
        self._gradient = np.zeros(cols)
        self._sample_state = self.state
        self.guard_time: float | None = None
        """Sample time [s] at which the Gauss-Newton guard tripped in this run, or None."""
        self.rearm_time: float | None = None
        """Sample time [s] at which the guard first gave the loop back to the optimiser after
        a trip (:func:`ocr.control.updates.handback_step`), or None."""
        self.guard_events: list[tuple[float, str]] = []
        """Every hand-back and re-arm of this run, in order: (sample time [s], ``"tripped"``
        or ``"re-armed"``); a re-armed optimiser on probation may trip again."""
        self._backend_arg = backend
        self._attach_backend()

    def _attach_backend(self) -> None:
        """Choose the backend of :meth:`step` and build the compiled period if it is that.

        (``ocr.control.compiled`` is imported with this module, not here: it records the
        functions it is the image of before any caller can replace one, so a patch made and
        undone before the first controller does not leave the whole process on Python.)"""
        self.backend, self.backend_note = resolve(self._backend_arg), ""
        self._compiled: CompiledPeriod | None = None
        self._packed: np.ndarray | None = None
        self._sample_packed: tuple[np.ndarray, int, Guard] | None = None
        if self.backend == "compiled":
            why = unsupported(self.params, self.workspace)
            if why is not None:
                if requested(self._backend_arg) == "compiled":
                    raise BackendError(f"the compiled control period does not support {why}; "
                                       "use backend 'auto' or 'python'")
                self.backend, self.backend_note = "python", f"{why} not compiled: Python period"
            else:
                self._compiled = CompiledPeriod(loaded_module(), self.params, self.workspace)

    def __getstate__(self) -> dict:
        self.state, self._sample_state = self.state, self._sample  # materialised
        state = dict(self.__dict__)
        state["_compiled"] = state["_packed"] = state["_sample_packed"] = None  # rebuilt
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if state.get("backend") == "compiled":
            self._attach_backend()

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Start a run: the optimiser's initial state, and the rest posture moved to ``q`` when
        it defaults to the start."""
        self.state = OptimiserState.initial(self.params, self._start)
        self._sample_state = self.state
        self._gradient = np.zeros(self.params.columns)
        self._signals = None
        self.guard_time = self.rearm_time = None
        self.guard_events = []
        null = self.workspace.null
        if null is not None and self._rest_from_start and q is not None:
            rest = check_posture(q, self.robot, self.model)
            null.set_rest(rest, task_jacobian(self.task, rest))

    @property
    def state(self) -> OptimiserState:
        """The optimiser's state at the next sample."""
        if self._state is None:  # held packed by the compiled period: its views, on demand
            assert self._compiled is not None and self._packed is not None
            self._state = self._compiled.unpack(self._packed, self._samples, self._guard)
        return self._state

    @state.setter
    def state(self, value: OptimiserState) -> None:
        self._state, self._packed = value, None

    @property
    def _sample(self) -> OptimiserState:
        """The state at the last sample (before its period's update)."""
        if self._sample_state is None:
            assert self._compiled is not None and self._sample_packed is not None
            self._sample_state = self._compiled.unpack(*self._sample_packed)
        return self._sample_state

    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: AnyTarget) -> np.ndarray:
        compiled = self._compiled
        if compiled is not None:
            packed = self._packed
            if packed is None:  # a state set from outside, or the first sample
                state = self.state
                packed, samples, guard = compiled.pack(state), state.samples, state.guard
            else:
                samples, guard = self._samples, self._guard
            out = compiled.step(packed, samples, q, v, target, guard)
            if out is not None:
                self._sample_state, self._sample_packed = self._state, (packed, samples, guard)
                tau, self._signals, self._gradient, self._packed, self._guard = out
                self._state, self._samples = None, samples + 1
                return tau
            # a non-finite value or a runaway (the Python period raises its own error), the
            # guard's trip, or a tripped guard (the hand-back runs in Python)
        self._sample_state = state = self.state
        period = optimal_period(self.params, self.workspace, state, t, q, v, target)
        self.state, self._signals, self._gradient = period.state, period.signals, period.gradient
        if period.state.guard[-1] != state.guard[-1]:
            tripped = bool(period.state.guard[-1])
            self.guard_events.append((t, "tripped" if tripped else "re-armed"))
            if tripped and self.guard_time is None:
                self.guard_time = t
            elif not tripped and self.rearm_time is None:
                self.rearm_time = t
        return period.tau

    @property
    def guard_tripped(self) -> bool:
        """Whether the Gauss-Newton guard has handed the loop back to the stabilising part
        (:func:`ocr.control.updates.guard_step`)."""
        return bool(self.state.guard[-1])

    @property
    def propagator(self) -> SensitivityPropagator:
        """The sensitivity integrator of the period."""
        return self.workspace.propagator

    @property
    def z(self) -> np.ndarray:
        """Integral of the task error [m s], of shape (m,)."""
        return self.state.z

    @property
    def force_o(self) -> np.ndarray:
        """Task force F_o [N] of the Gauss-Newton rule, of shape (m,)."""
        if not self.params.task_force:
            raise AttributeError("force_o exists only with update = 'gauss-newton'")
        return self.state.decision

    @property
    def tau_o(self) -> np.ndarray:
        """Current optimal torque τ_o [N m], of shape (n,) (with the Gauss-Newton rule, Jᵀ F_o
        at the last sample)."""
        if self.params.task_force:
            return self._signals.tau_o if self._signals is not None else np.zeros(self.n)
        return self.state.decision

    @property
    def gradient(self) -> np.ndarray:
        """∂I/∂u at the last sample, of shape (n,) (τ_o) or (m,) (F_o)."""
        return self._gradient

    @property
    def s_q(self) -> np.ndarray:
        """S_q = ∂q/∂u for the next sample, of shape (n, n) or (n, m)."""
        return self.state.s_q

    @property
    def s_v(self) -> np.ndarray:
        """S_v = ∂q̇/∂u for the next sample, of shape (n, n) or (n, m)."""
        return self.state.s_v

    @property
    def s_z(self) -> np.ndarray:
        """S_z = ∂z/∂u for the next sample, of shape (m, n) or (m, m)."""
        return self.state.s_z

    @property
    def sample_sensitivities(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(S_q, S_v, S_z) at the last sample, before the period's update; with the
        Gauss-Newton rule they are ∂/∂F_o, of shapes (n, m), (n, m), (m, m)."""
        s = self._sample
        return s.s_q, s.s_v, s.s_z
