"""The compiled control period: :func:`ocr.control.period.optimal_period` in one C++ call.

``ocr._native.OptimalPeriod`` (src/native/period.cpp) is the C++ image of the Python period for
the configurations listed here, and only those: :func:`unsupported` checks an explicit whitelist
of the fields of :class:`~ocr.control.period.OptimiserParams`, its gains and
:class:`~ocr.control.period.Workspace` (a field added later, by anyone, is not in it, so such a
configuration runs the Python period until the C++ learns it), the task's type and the
evaluators' types and options. Today that is:

- a :class:`~ocr.kinematics.tasks.PositionTask` (any subset of x, y, z), an
  :class:`~ocr.kinematics.tasks.OrientationTask` (any subset of rx, ry, rz) or a
  :class:`~ocr.kinematics.tasks.PoseTask` (any subset of the six axes), with the task's weights
  (src/native/task_kinematics.cpp: the log map, its Jacobian and derivative, the drift and
  second-order terms of the Python classes; the target's rotation and angular velocity);
- either update rule (``"gradient"`` or ``"gauss-newton"``, ramp or not), with or without the
  clamp, ``freeze``, ``max_tau_o``;
- ``sensitivity = "closed-loop"`` or ``"reduced"``, the analytic RK4 scheme or a cheaper one
  (``"heun"``, ``"rk4-frozen"``, ``"euler"``: :mod:`ocr.control.schemes`) with any number of
  substeps;
- PID gains with or without the integral limit, joint damping, gravity feed-forward;
- the null-space posture and joint-limit terms (:class:`~ocr.control.nullspace.NullSpaceTerm`),
  with either metric.

:class:`CompiledPeriod` keeps the interface of the Python period: the same
:class:`~ocr.control.period.Period`, fresh arrays each period (views of one buffer). When the
C++ period finds a non-finite torque or sensitivity, or a runaway τ_o, it says so and the Python
period reruns the same sample, which raises the library's own error with its advice.
"""

from __future__ import annotations

import dataclasses
from types import ModuleType
from typing import Any

import numpy as np

from ocr.control.base import AnyTarget, ControlSignals
from ocr.control.constants import LIMIT_DAMPING_BAND, LIMIT_DAMPING_HOLD
from ocr.control.gains import OptimalGains, PIDGains
from ocr.control.nullspace import NULL_METRICS, GravityTerm, NullSpaceGains, NullSpaceTerm
from ocr.control.period import OptimiserParams, OptimiserState, Period, Workspace, optimal_period
from ocr.control.sensitivity import SensitivityPropagator
from ocr.control.updates import GUARD_OFF, GaussNewtonGains, Guard, guard_step
from ocr.kinematics.tasks.base import Task
from ocr.kinematics.tasks.orientation import AngularPart, OrientationTask
from ocr.kinematics.tasks.pose import PoseTask
from ocr.kinematics.tasks.position import LinearPart, PositionTask
from ocr.numerics import all_finite

__all__ = ["CompiledPeriod", "unsupported"]

_FIELDS = {
    OptimiserParams: {"pid", "optimal", "rule", "gauss_newton", "sample_time", "tau_max",
                      "joint_damping", "sensitivity", "clamp", "freeze", "max_tau_o", "weights",
                      "step_scale", "damped", "cost_weight", "guarded", "guard_window",
                      "guard_fast_window"},
    PIDGains: {"kp", "kd", "ki", "integral_limit"},
    OptimalGains: {"k_o", "alpha", "gamma", "gamma_units"},
    GaussNewtonGains: {"time_constant", "damping", "ramp", "guard", "handback", "rearm",
                       "window", "fast_window"},  # the hand-back and its re-arm run in Python
    Workspace: {"task", "propagator", "gravity", "null", "eye"},
    NullSpaceGains: {"stiffness", "damping", "limit_stiffness", "limit_damping", "limit_band",
                     "regularisation", "metric"},
}
"""The fields the compiled period knows, per class: any other field means Python."""

_ATTRIBUTES = {
    PositionTask: {"model", "data", "frame_id", "axes", "labels", "units", "linear"},
    OrientationTask: {"model", "data", "frame_id", "angular", "labels", "units", "scale"},
    PoseTask: {"model", "data", "frame_id", "linear", "angular", "labels", "units", "scale",
               "_lin_axes"},
    LinearPart: {"axes", "rows", "_gather", "_flat", "_nm"},
    AngularPart: {"axes", "rows", "_gather"},
    SensitivityPropagator: {"model", "data", "scheme", "substeps", "columns", "_rk4"},
    GravityTerm: {"model", "data"},
    NullSpaceTerm: {"model", "gains", "_eye_m", "q_rest", "metric", "eps", "_eye_n", "_flat",
                    "_iq", "_iv", "_lo", "_hi", "_band", "_kl", "_cl", "_damped"},
}
"""The instance attributes the compiled period knows of the evaluators it replaces."""

_SCHEME_CODES = {"rk4": 0, "heun": 1, "rk4-frozen": 2, "euler": 3}
"""The compiled sensitivity schemes and their codes in the C++ (OptimalPeriod.set_scheme)."""

_TASK_KINDS = {PositionTask: 0, OrientationTask: 1, PoseTask: 2}
"""The compiled task types (exactly these, not subclasses) and their kind codes in the C++
(src/native/task_kinematics.hpp)."""


def _code() -> dict[str, object]:
    """The Python functions the C++ period is the image of (a patched one means Python)."""
    from ocr.control import period, pid, schemes, updates
    from ocr.kinematics.tasks import orientation, position, so3

    return {
        "PositionTask.evaluate": PositionTask.evaluate,
        "PositionTask._kinematics": PositionTask._kinematics,
        "LinearPart.terms": position.LinearPart.terms,
        "Task._kinematics": Task._kinematics,
        "OrientationTask.evaluate": OrientationTask.evaluate,
        "OrientationTask._kinematics": OrientationTask._kinematics,
        "PoseTask.evaluate": PoseTask.evaluate,
        "PoseTask._kinematics": PoseTask._kinematics,
        "PoseTask._position_terms": PoseTask._position_terms,
        "AngularPart.terms": AngularPart.terms,
        "orientation.angular_hessian": orientation.angular_hessian,
        "orientation.inv_right_jacobian_derivative": orientation.inv_right_jacobian_derivative,
        "so3.log_coefficients": so3.log_coefficients,
        "SensitivityPropagator.step": SensitivityPropagator.step,
        "schemes.heun_step": schemes.heun_step,
        "schemes.frozen_step": schemes.frozen_step,
        "schemes.euler_step": schemes.euler_step,
        "GravityTerm.evaluate": GravityTerm.evaluate,
        "NullSpaceTerm.evaluate": NullSpaceTerm.evaluate,
        "NullSpaceTerm.projector": NullSpaceTerm.projector,
        "NullSpaceTerm.limit_torque": NullSpaceTerm.limit_torque,
        "NullSpaceTerm.limit_damper": NullSpaceTerm.limit_damper,
        "period.optimal_period": period.optimal_period,
        "period._update": period._update,
        "period.saturate": period.saturate,
        "period.advance_integral": period.advance_integral,
        "pid.advance_integral": pid.advance_integral,
        "period.gauss_newton_step": period.gauss_newton_step,
        "period.clamp_task_force": period.clamp_task_force,
        "updates.gauss_newton_step": updates.gauss_newton_step,
        "GaussNewtonGains.rate": GaussNewtonGains.rate,
        "OptimalGains.step_scale": OptimalGains.step_scale,
    }


_ORIGINAL = _code()


def _unknown_fields(obj: Any) -> str | None:
    cls = type(obj)
    known = _FIELDS.get(cls)
    if known is None:
        return f"a {cls.__name__}"
    extra = sorted({f.name for f in dataclasses.fields(obj)} - known)
    return f"{cls.__name__} field(s) {', '.join(extra)}" if extra else None


def _unknown_attributes(obj: object) -> str | None:
    extra = sorted(set(vars(obj)) - _ATTRIBUTES[type(obj)])
    return f"{type(obj).__name__} attribute(s) {', '.join(extra)}" if extra else None


def unsupported(params: OptimiserParams, work: Workspace) -> str | None:
    """Why the compiled period cannot run this configuration, or None when it can."""
    patched = [name for name, fn in _code().items() if fn is not _ORIGINAL[name]]
    if patched:
        return f"a replaced {', '.join(patched)}"
    for obj in (params, params.pid, params.optimal, params.gauss_newton, work):
        why = _unknown_fields(obj)
        if why is not None:
            return why
    task, prop = work.task, work.propagator
    if type(task) not in _TASK_KINDS:
        return f"a {type(task).__name__} (only the position, orientation and pose tasks are " \
               "compiled)"
    parts = [getattr(task, name, None) for name in ("linear", "angular")]
    for evaluator in (task, *parts, prop, work.gravity, work.null):
        if evaluator is not None and type(evaluator) in _ATTRIBUTES:
            why = _unknown_attributes(evaluator)
            if why is not None:
                return why
    if params.weights is not None and np.shape(params.weights) != (task.m,):
        return "task weights of another size than the task's"
    if params.rule not in ("gradient", "gauss-newton"):
        return f"the update rule {params.rule!r}"
    if params.sensitivity not in ("closed-loop", "reduced"):
        return f"sensitivity {params.sensitivity!r}"
    if type(prop) is not SensitivityPropagator:
        return f"a {type(prop).__name__}"
    if prop.scheme not in _SCHEME_CODES:
        return f"the {prop.scheme} sensitivity scheme"
    if prop.columns != params.columns or prop.model is not task.model:
        return "a propagator of another size or model"
    if work.gravity is not None and (type(work.gravity) is not GravityTerm
                                     or work.gravity.model is not task.model):
        return "a gravity term of another type or model"
    null = work.null
    if null is not None:
        if type(null) is not NullSpaceTerm or null.model is not task.model:
            return "a null-space term of another type or model"
        why = _unknown_fields(null.gains)
        if why is not None:
            return why
        if null.gains.metric not in NULL_METRICS:
            return f"the null-space metric {null.gains.metric!r}"
    return None


def _axis_codes(task: Task) -> list[int]:
    """The task's axes as the C++ codes them: 0-2 for x y z, 3-5 for rx ry rz (linear first)."""
    linear, angular = getattr(task, "linear", None), getattr(task, "angular", None)
    codes = [] if linear is None else [int(a) for a in linear.axes]
    return codes + ([] if angular is None else [3 + int(a) for a in angular.axes])


def _target_arrays(kind: int, target: Any, buffers: tuple[np.ndarray, np.ndarray]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The target as the C++ reads it (src/native/task_kinematics.hpp): (x_d, ẋ_d) on the
    axes of a position task; (R_d row-major (9,), ω_d (3,)) of an orientation target; (x_d (3,)
    and R_d (9,), ẋ_d (3,) and ω_d (3,)) of a pose target, written into ``buffers`` (the
    value's and the rate's, sized for the kind; read by the C++ call only)."""
    if kind == 0:
        return target.x, target.xd
    value, rate = buffers
    if kind == 1:
        value[:] = np.reshape(target.rotation, 9)
        rate[:] = target.angular_velocity
    else:
        value[:3], value[3:] = target.x, np.reshape(target.rotation, 9)
        rate[:3], rate[3:] = target.xd, target.angular_velocity
    return value, rate


def _vector(x: np.ndarray | None) -> list[float]:
    return [] if x is None else [float(v) for v in np.asarray(x, dtype=float).reshape(-1)]


class CompiledPeriod:
    """The C++ period for one controller's parameters and evaluators (checked by
    :func:`unsupported` first).

    Args:
        module: The extension (:func:`ocr.backend.compiled_module`).
        params: The period's fixed parameters.
        work: The Python evaluators (the fallback for errors; their models are the C++'s).
    """

    def __init__(self, module: ModuleType, params: OptimiserParams, work: Workspace) -> None:
        self.params, self.work = params, work
        task, p, g = work.task, params, params.pid
        kind = _TASK_KINDS[type(task)]  # (checked by unsupported)
        vectors = [_vector(g.kp), _vector(g.kd), _vector(g.ki), _vector(g.integral_limit),
                   _vector(p.optimal.alpha), _vector(p.cost_weight), _vector(p.optimal.k_o),
                   _vector(p.step_scale), _vector(p.tau_max), _vector(p.joint_damping)]
        scalars = [float(p.sample_time), float(p.max_tau_o),
                   float(p.gauss_newton.time_constant), float(p.gauss_newton.damping)]
        self.native = module.OptimalPeriod(
            task.model, int(task.frame_id), _axis_codes(task), p.task_force,
            vectors, scalars, bool(p.clamp), bool(p.freeze), p.sensitivity == "closed-loop",
            bool(p.gauss_newton.ramp), work.gravity is not None, int(work.propagator.substeps))
        self.native.set_task(kind, _vector(p.weights))
        self.native.set_scheme(_SCHEME_CODES[work.propagator.scheme])
        self._kind = kind
        self._target = (np.empty(9 if kind == 1 else 12), np.empty(3 if kind == 1 else 6))
        self._rest = None
        null = work.null
        if null is not None:
            ng = null.gains
            self.native.set_null(_vector(ng.stiffness), _vector(ng.damping), _vector(null._iq),
                                 _vector(null._iv), _vector(null._lo), _vector(null._hi),
                                 _vector(null._band), _vector(null._kl), _vector(null._cl),
                                 LIMIT_DAMPING_BAND, LIMIT_DAMPING_HOLD)
            self._push_rest()
        n, m, c = p.n, p.m, p.columns
        nc = n * c
        self._sizes = (self.native.state_size, self.native.signal_size)
        o = np.cumsum([0, c, nc, nc, m * c, m])
        self._state = (slice(o[0], o[1]), slice(o[1], o[2]), slice(o[2], o[3]),
                       slice(o[3], o[4]), slice(o[4], o[5]))
        s = np.cumsum([0, m, m, m, n, n, n, 1, c])
        self._signals = tuple(slice(s[i], s[i + 1]) for i in range(8))
        self._shapes = ((n, c), (m, c))

    def _push_rest(self) -> None:
        """The null-space term's rest posture, metric and ε (set again by its ``set_rest``)."""
        null = self.work.null
        assert null is not None
        self.native.set_rest(_vector(null.q_rest), _vector(null.metric), float(null.eps))
        self._rest = null.q_rest

    def pack(self, state: OptimiserState) -> np.ndarray:
        """The state as the C++ reads it (one flat array)."""
        return np.concatenate([state.decision.reshape(-1), state.s_q.reshape(-1),
                               state.s_v.reshape(-1), state.s_z.reshape(-1), state.z])

    def unpack(self, packed: np.ndarray, samples: int, guard: Guard = GUARD_OFF
               ) -> OptimiserState:
        """The state of a packed array (views of it), with its sample count and guard."""
        a, b, c, d, z = self._state
        nc_shape, mc_shape = self._shapes
        return OptimiserState(packed[a], packed[b].reshape(nc_shape),
                              packed[c].reshape(nc_shape), packed[d].reshape(mc_shape),
                              packed[z], samples, guard)

    def step(self, packed: np.ndarray, samples: int, q: np.ndarray, v: np.ndarray,
             target: AnyTarget, guard: Guard = GUARD_OFF
             ) -> tuple[np.ndarray, ControlSignals, np.ndarray, np.ndarray, Guard] | None:
        """One period from a packed state: (τ, signals, ∂I/∂u, the next state packed, the next
        guard state), or None when the sample must be rerun by the Python period: it raises
        (a non-finite value, a runaway), or the Gauss-Newton guard trips on this sample or has
        tripped (the hand-back, :func:`ocr.control.period._handed_back`, runs in Python)."""
        if guard[-1]:
            return None
        self._check_rest()
        nxt, sig = np.empty(self._sizes[0]), np.empty(self._sizes[1])
        saturated = np.empty(self.params.n, dtype=bool)
        value, rate = _target_arrays(self._kind, target, self._target)
        if self.native.step(q, v, value, rate, packed, samples, nxt, sig, saturated):
            return None
        e, edot, force, tau_c, tau_o, tau, cost, gradient = self._signals
        tau_arr = sig[tau]
        signals = ControlSignals(sig[e], sig[edot], sig[force], sig[tau_c], sig[tau_o], tau_arr,
                                 saturated, float(sig[cost.start]))
        p = self.params
        if p.guarded:  # as the Python period: the cost's windows, then an overflow of the step
            guard = guard_step(guard, signals.cost, samples, p.guard_window,
                               p.guard_fast_window)
            if guard[-1] or not all_finite(nxt):
                return None
        return tau_arr, signals, sig[gradient], nxt, guard

    def __call__(self, state: OptimiserState, t: float, q: np.ndarray, v: np.ndarray,
                 target: AnyTarget, packed: np.ndarray | None = None
                 ) -> tuple[Period, np.ndarray | None]:
        """One period (as :func:`~ocr.control.period.optimal_period`) and the next state packed
        (None when the Python period ran the sample).

        Args:
            state: The optimiser's state at the sample.
            t, q, v, target: As for :func:`~ocr.control.period.optimal_period`.
            packed: ``state`` packed, or None.
        """
        if packed is None:
            packed = self.pack(state)
        out = self.step(packed, state.samples, q, v, target, state.guard)
        if out is None:  # the Python period: the library's error, or the guard's hand-back
            return optimal_period(self.params, self.work, state, t, q, v, target), None
        tau, signals, gradient, nxt, guard = out
        return Period(tau, signals, self.unpack(nxt, state.samples + 1, guard), gradient), nxt

    def _check_rest(self) -> None:
        if self._rest is not None and self.work.null.q_rest is not self._rest:
            self._push_rest()  # NullSpaceTerm.set_rest replaces q_rest, the metric and eps

    def kernel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, repeats: int = 1) -> None:
        """Only the period's Pinocchio calls, from C++, ``repeats`` times (benchmarks)."""
        self.native.kernel(q, v, tau, int(repeats))
