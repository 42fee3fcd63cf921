"""The controller types with the on-line optimal part: ``pid+oc`` (the paper's Cartesian PID plus
the optimiser) and ``pid+g+oc`` (the same with the model's gravity feed-forward). Registered by
:mod:`ocr.control.registry`.

The optimiser's ``update`` is a choice: ``"gradient"`` is the paper's step (11) on a joint
torque with its γ (the bundled paper experiment uses it); ``"gauss-newton"``, the default, is
the scale-free step on a task force, set by one time constant (docs/method.md). With it the
optimiser owns the steady state, so the PID's integral defaults to zero, and a redundant arm
gets the null-space posture and joint-limit terms by default.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ocr.control.base import Controller
from ocr.control.constants import (
    LIMIT_BAND,
    LIMIT_RATIO,
    NULL_REGULARISATION,
    SAMPLE_TIME,
    TIME_CONSTANT,
)
from ocr.control.controller_type import BuildContext, ControllerType, times
from ocr.control.defaults import (
    constrains_orientation,
    default_gauss_newton_gains,
    default_nullspace_gains,
    default_optimal_gains,
    default_time_constant,
    task_size,
)
from ocr.control.gains import GAMMA_UNITS, OptimalGains
from ocr.control.nullspace import NULL_METRICS, NullSpaceGains
from ocr.control.optimal import SENSITIVITY_MODELS, OnlineOptimalController
from ocr.control.sensitivity import SCHEMES
from ocr.control.types_basic import PID_KEYS, pid_defaults, pid_gains
from ocr.control.updates import HANDBACKS, UPDATE_RULES, GaussNewtonGains
from ocr.exceptions import GainError
from ocr.keys import BOOL, INT, NUMBER, NUMBERS, STR, Key
from ocr.robots.model import RobotModel

__all__ = ["MAX_SENSITIVITY_SUBSTEPS", "OPTIMAL_KEYS", "OPTIMAL_TYPES"]

MAX_SENSITIVITY_SUBSTEPS = 1000
"""Cap on the RK4 steps of the sensitivities per control period."""
GN = "gauss-newton"
_GN_DEFAULT = default_gauss_newton_gains()

OPTIMAL_KEYS = (
    Key("k_o", NUMBERS, "", None, "cost weight K_o per task axis", "10"),
    Key("alpha", NUMBERS, "1/s", None, "weight α of e in w = α e + ė", "10"),
    Key("update", STR, "", GN, "the optimiser's step: the paper's gradient on τ_o, or the "
        "scale-free Gauss-Newton step on a task force", choices=UPDATE_RULES),
    Key("gamma", NUMBERS, "1/s or 1", None, "gradient update: step γ per joint (unit: "
        "gamma_units)", "0.1 M_ii(q0) / 0.05 kg m²"),
    Key("gamma_units", STR, "", "flow", "gradient update: γ as a flow gain or a per-sample "
        "step", choices=GAMMA_UNITS),
    Key("time_constant", NUMBER, "s", _GN_DEFAULT.time_constant, "gauss-newton update: T_c, "
        "the predicted w shrinks by T_s/T_c per period", "0.02; on a position task with n = m, "
        "0.2/σ_min of the PD's slowest mode at the start if longer (at most 0.25)"),
    Key("lm_damping", NUMBER, "", _GN_DEFAULT.damping, "gauss-newton update: λ relative to "
        "trace(GᵀK_oG)/m"),
    Key("ramp", BOOL, "", _GN_DEFAULT.ramp, "gauss-newton update: ramp the rate over the "
        "first T_c"),
    Key("guard", BOOL, "", _GN_DEFAULT.guard, "gauss-newton update: hand the loop back to the "
        "PID with gravity (F_o and the null-space posture fade, an integral takes over) once "
        "the cost I rises persistently or the sensitivities overflow"),
    Key("guard_handback", STR, "", _GN_DEFAULT.handback, "gauss-newton update: what the "
        "guard's hand-back keeps of the null-space terms: none (pid), the joint-limit barrier "
        "and the damper (barrier) or all (nullspace)", choices=HANDBACKS),
    Key("guard_rearm", BOOL, "", _GN_DEFAULT.rearm, "gauss-newton update: give the loop back "
        "to the optimiser when, 5 guard windows after a trip, the cost is still above the "
        "tripping window's (the PID is losing the path too); false: hand back for good"),
    Key("guard_window", NUMBER, "T_c", _GN_DEFAULT.window, "gauss-newton update: the guard's "
        "window, in time constants T_c: shorter catches a fast burst sooner and trips on "
        "faster noise (docs/comparison.md, \"The guard's window\")"),
    Key("guard_fast_window", NUMBER, "T_c", _GN_DEFAULT.fast_window, "gauss-newton update: "
        "the guard's fast windows, in time constants T_c, watched beside the others with the "
        "same rule (a burst that outgrows the long windows); 0: none"),
    Key("gravity_feedforward", BOOL, "", False, "add the model's g(q), with ∂g/∂q in the "
        "sensitivities", "false (pid+oc), true (pid+g+oc)"),
    Key("nullspace", BOOL, "", None, "null-space posture and joint-limit terms (n > m)",
        "true with gauss-newton on a redundant arm"),
    Key("null_stiffness", NUMBERS, "N m/rad", None, "posture stiffness K_n per joint",
        "10² Ĩ_i, Ĩ_i = √(I_i max I), I_i = 1/(M⁻¹(q0))_ii"),
    Key("null_damping", NUMBERS, "N m s/rad", None, "posture damping B_n per joint",
        "2·10 Ĩ_i"),
    Key("limit_stiffness", NUMBERS, "N m/rad", None, "joint-limit barrier stiffness per joint",
        "16 K_n"),
    Key("limit_damping", NUMBERS, "N m s/rad", None, "damper of the joint-limit barrier per "
        "joint: c_l (δ/(2s) − 1) q̇ on a joint approaching its limit within half the band (s "
        "the margin, δ the band; held at c_l below δ/4)", "6 √limit_ratio B_n"),
    Key("limit_band", NUMBER, "", LIMIT_BAND, "band of each joint's range where the barrier acts"),
    Key("limit_ratio", NUMBER, "", LIMIT_RATIO, "default limit_stiffness as a multiple of the "
        "posture stiffness K_n (at the edge of the band)"),
    Key("null_regularisation", NUMBER, "", NULL_REGULARISATION, "ε of the projector, relative to "
        "trace(J Jᵀ)/m at the rest posture"),
    Key("null_metric", STR, "", None, "metric W of the null-space projector: identity "
        "(kinematic) or inertia (M⁻¹ at the rest posture, dynamically consistent there)",
        "inertia (identity on a task with rotational axes)", choices=NULL_METRICS),
    Key("rest_posture", NUMBERS, "rad", None, "rest posture of the null-space term, one value "
        "per joint", "the start posture"),
    Key("sensitivity", STR, "", "closed-loop", "sensitivity model (reduced: an ablation)",
        choices=SENSITIVITY_MODELS),
    Key("scheme", STR, "", "rk4", "sensitivity integration: rk4 (4 ABA derivatives per "
        "period), heun (2), rk4-frozen (1, coefficients held at the sample), euler (1; not "
        "recommended), finite-difference (reference)", choices=SCHEMES),
    Key("substeps", INT, "", 1, "integration steps of the sensitivities per control period"),
    Key("clamp_tau_o", BOOL, "", True, "keep τ_o within the torque bound"),
)
"""Keys of the optimal part (the ``[optimal]`` table)."""
_FIXED = ("sensitivity", "scheme", "substeps", "clamp_tau_o")
_GN_KEYS = ("time_constant", "lm_damping", "ramp", "guard", "guard_handback", "guard_rearm",
            "guard_window", "guard_fast_window")
_GRADIENT_KEYS = ("gamma_units",)


def _defaults(gravity: bool):
    def defaults(robot: RobotModel, q0: np.ndarray, given: dict[str, Any], task=None,
                 sample_time: float = SAMPLE_TIME) -> dict[str, Any]:
        update = given.get("update", GN)
        gn = update == GN
        gains = default_optimal_gains(robot, q=q0, task=task)
        pid = pid_defaults(robot, q0, integral=not gn, task=task, sample_time=sample_time,
                           shape=given.get("pd_shape", "auto"))
        out = {**pid, "k_o": gains.k_o,
               "alpha": gains.alpha, "update": update, "gravity_feedforward": gravity}
        keys = {k.name: k for k in OPTIMAL_KEYS}
        if gn:
            out.update({k: keys[k].default for k in _GN_KEYS})
            out["time_constant"] = _time_constant(robot, q0, given, out, task)
        else:
            out.update({"gamma": gains.gamma, "gamma_units": keys["gamma_units"].default})
        null = default_nullspace_gains(robot, q=q0, task=task,
                                       limit_ratio=float(given.get("limit_ratio", LIMIT_RATIO)))
        out["nullspace"] = bool(given.get("nullspace", gn and null is not None))
        if out["nullspace"] and null is not None:
            out.update({"null_stiffness": null.stiffness, "null_damping": null.damping,
                        "limit_stiffness": null.limit_stiffness,
                        "limit_damping": null.limit_damping,
                        "limit_band": null.limit_band,
                        "limit_ratio": float(given.get("limit_ratio", LIMIT_RATIO)),
                        "null_regularisation": null.regularisation,
                        "null_metric": null.metric})
            if constrains_orientation(task):  # the null-space damper damps the self-motion:
                out["joint_damping"] = np.zeros(robot.nv)  # B would only drag the task
        out.update({k: keys[k].default for k in _FIXED})
        return out
    return defaults


def _time_constant(robot: RobotModel, q0: np.ndarray, given: dict[str, Any],
                   defaults: dict[str, Any], task) -> float:
    """The default T_c for the PID's gains and joint damping (the user's, when given and well
    formed)."""
    sizes = {"kp": task_size(robot, task), "kd": task_size(robot, task), "joint_damping": robot.nv}
    try:
        kp, kd, damping = (np.broadcast_to(np.asarray(given.get(k, defaults[k]), dtype=float)
                                           .reshape(-1), (size,)) for k, size in sizes.items())
    except (TypeError, ValueError):
        return TIME_CONSTANT  # the PID's own validation names the bad gain
    if not (np.all(np.isfinite(kp) & (kp > 0.0))
            and all(np.all(np.isfinite(x) & (x >= 0.0)) for x in (kd, damping))):
        return TIME_CONSTANT
    return default_time_constant(robot, kp, kd, q=q0, task=task, joint_damping=damping)


def _rest(robot: RobotModel, coordinates) -> np.ndarray | None:
    if coordinates is None:
        return None
    values = np.asarray(coordinates, dtype=float).reshape(-1)
    if values.shape != (robot.nv,):
        raise GainError(f"rest_posture needs {robot.nv} joint values, got {values.size}")
    return pin.integrate(robot.model, pin.neutral(robot.model), values)


def _make(robot: RobotModel, t, ctx: BuildContext, name: str) -> Controller:
    if not 1 <= int(t["substeps"]) <= MAX_SENSITIVITY_SUBSTEPS:
        raise GainError(f"sensitivity substeps = {t['substeps']!r} must be in "
                        f"1..{MAX_SENSITIVITY_SUBSTEPS}")
    m = task_size(robot, ctx.task)
    optimal = OptimalGains.create(m, robot.nv, t["k_o"], t["alpha"], t.get("gamma", 0.0),
                                  t.get("gamma_units", "flow"))
    gauss_newton = None
    if t["update"] == GN:
        gauss_newton = GaussNewtonGains.create(t["time_constant"], t["lm_damping"], t["ramp"],
                                               t.get("guard", _GN_DEFAULT.guard),
                                               t.get("guard_handback", _GN_DEFAULT.handback),
                                               t.get("guard_rearm", _GN_DEFAULT.rearm),
                                               t.get("guard_window", _GN_DEFAULT.window),
                                               t.get("guard_fast_window",
                                                     _GN_DEFAULT.fast_window))
    null = None
    if t.get("nullspace"):
        if robot.nv <= m:
            raise GainError(f"nullspace needs a redundant arm (n > m); {robot.name} has "
                            f"n = {robot.nv}, m = {m}: set nullspace = false")
        null = NullSpaceGains.create(robot.nv, t["null_stiffness"], t["null_damping"],
                                     t.get("limit_stiffness", 0.0),
                                     t.get("limit_band", LIMIT_BAND),
                                     t.get("null_regularisation", NULL_REGULARISATION),
                                     t.get("null_metric", "inertia"),
                                     t.get("limit_damping", 0.0))
    return OnlineOptimalController(
        robot, pid_gains(robot, t, ctx.task), optimal, ctx.sample_time, ctx.torque_limit, ctx.model,
        sensitivity=t["sensitivity"], scheme=t["scheme"], substeps=int(t["substeps"]),
        clamp_tau_o=t["clamp_tau_o"], joint_damping=t["joint_damping"], update=t["update"],
        gauss_newton=gauss_newton, gravity_feedforward=bool(t["gravity_feedforward"]),
        nullspace=null, q_rest=_rest(robot, t.get("rest_posture")), name=name, task=ctx.task,
        backend=ctx.backend)


def _scale(t: dict[str, Any], s: float) -> dict[str, Any]:
    """The optimiser's rate: γ by s (gradient), or 1/T_c by s (gauss-newton)."""
    if t["update"] == GN:
        return {**t, "time_constant": float(t["time_constant"]) / s}
    return times(t, {"gamma": s})


OPTIMAL_TYPES = (
    ControllerType("pid+oc", "Cartesian PID plus on-line optimal control (update: the "
                   "scale-free gauss-newton, or the paper's gradient)", PID_KEYS + OPTIMAL_KEYS,
                   ("pid", "optimal"), _defaults(False), _make, _scale),
    ControllerType("pid+g+oc", "pid+oc with the model's gravity feed-forward (the "
                   "recommended setting for arms under gravity)", PID_KEYS + OPTIMAL_KEYS,
                   ("pid", "optimal"), _defaults(True), _make, _scale),
)
"""The types with the optimal part."""
