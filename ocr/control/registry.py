"""The controller types of ocr, one record each: name, description, gain keys, defaults, builder.

Everything that needs to know which controllers exist reads :data:`CONTROLLERS`: configuration
validation, the experiment runner, ``ocr run --controller`` and ``ocr controllers``, the studies
and the documentation. Adding a controller type is adding one :class:`ControllerType` here.

A controller is built from a table of its gain keys (as in a ``[[controllers]]`` table of an
experiment file). Keys the table leaves out take the type's defaults for the arm
(:meth:`ControllerType.defaults`, scaled to the arm by :mod:`ocr.control.defaults`), and
:meth:`ControllerType.effective` gives the complete table that was used, so a results folder
records exactly what ran.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ocr.control.base import Controller
from ocr.control.baselines import DifferentialIKPD, IKPDGains, OperationalSpaceController, OSCGains
from ocr.control.defaults import default_joint_damping, default_optimal_gains, default_pid_gains
from ocr.control.gains import GAMMA_UNITS, OptimalGains, PIDGains
from ocr.control.optimal import SENSITIVITY_MODELS, OnlineOptimalController
from ocr.control.pid import CartesianPID
from ocr.control.sensitivity import SCHEMES
from ocr.exceptions import ConfigError, GainError
from ocr.keys import BOOL, INT, NUMBER, NUMBERS, STR, Key, suggest
from ocr.robots.model import RobotModel

__all__ = ["COMMON_KEYS", "CONTROLLERS", "BuildContext", "ControllerType", "build_controller",
           "controller_type"]


MAX_SENSITIVITY_SUBSTEPS = 1000
"""Cap on the RK4 steps of the sensitivities per control period."""


@dataclass(frozen=True)
class BuildContext:
    """What every controller is built with besides its gains.

    Attributes:
        sample_time: Control period T_s [s].
        torque_limit: Per-joint torque bound [N m] (scalar or (n,)), or None for the model's
            effort limits.
        model: The controller's own Pinocchio model, or None for the robot's.
    """

    sample_time: float = 1e-3
    torque_limit: float | list[float] | None = None
    model: pin.Model | None = None


@dataclass(frozen=True)
class ControllerType:
    """One controller type.

    Attributes:
        name: Type name, as in ``type = "pid+oc"`` and ``--controller``.
        description: One line for ``ocr controllers`` and the docs.
        keys: Its gain and option keys (beyond ``name`` and ``type``).
        shared_tables: The experiment's shared gain tables merged into its table
            (``"pid"``, ``"optimal"``), the controller's own keys winning.
        defaults: Arm-scaled default of every key that has one: ``defaults(robot)`` → table.
        make: Builds the controller from a complete table: ``make(robot, table, context,
            name)``.
        scale: The type's main gains scaled by one factor s (the knob a tuning search turns):
            ``scale(table, s)`` → table, from a complete table.
    """

    name: str
    description: str
    keys: tuple[Key, ...]
    shared_tables: tuple[str, ...]
    defaults: Callable[[RobotModel], dict[str, Any]]
    make: Callable[[RobotModel, Mapping[str, Any], BuildContext, str], Controller]
    scale: Callable[[dict[str, Any], float], dict[str, Any]]

    @property
    def key_names(self) -> tuple[str, ...]:
        """Names of its keys."""
        return tuple(k.name for k in self.keys)

    def effective(self, robot: RobotModel, table: Mapping[str, Any]) -> dict[str, Any]:
        """The complete table a controller of this type runs with on ``robot``: ``table``'s
        gains over the arm's defaults, numbers as plain floats (TOML-ready).

        Raises:
            ConfigError: ``table`` has a key this type does not take.
        """
        extra = [k for k in table if k not in self.key_names and k not in COMMON_NAMES]
        if extra:
            raise ConfigError(f"controller type {self.name!r} takes no key {extra[0]!r}; "
                              f"{suggest(extra[0], self.key_names, 'its keys')}")
        out = {k: _plain(v) for k, v in self.defaults(robot).items()}
        out.update({k: v for k, v in table.items() if k not in COMMON_NAMES})
        return out

    def scaled(self, robot: RobotModel, table: Mapping[str, Any], s: float) -> dict[str, Any]:
        """The complete table with the main gains scaled by ``s`` > 0 (see :attr:`scale`)."""
        if not (s > 0 and np.isfinite(s)):
            raise ConfigError(f"gain scale {s!r} must be a positive number")
        out = self.scale(self.effective(robot, table), float(s))
        return {k: _plain(v) for k, v in out.items()}

    def build(self, robot: RobotModel, table: Mapping[str, Any],
              context: BuildContext | None = None) -> Controller:
        """A controller of this type from a (possibly partial) table of its keys.

        Raises:
            ConfigError: a key this type does not take. GainError: invalid gains.
        """
        name = str(table.get("name", self.name))
        return self.make(robot, self.effective(robot, table), context or BuildContext(), name)


def _plain(value: Any) -> Any:
    """Numbers and arrays as Python floats and lists (what a TOML file holds)."""
    if isinstance(value, np.ndarray):
        return [float(v) for v in value.reshape(-1)]
    if isinstance(value, (np.floating, np.integer)):
        return float(value)
    return value


COMMON_KEYS = (
    Key("name", STR, "", None, "name in tables and results (default the type)"),
    Key("type", STR, "", "pid+oc", "the controller type (see `ocr controllers`)"),
)
COMMON_NAMES = tuple(k.name for k in COMMON_KEYS)

_PID_KEYS = (
    Key("kp", NUMBERS, "N/m", None, "Cartesian stiffness K_p per task axis",
        "Λ_ii ω², ω = 25 rad/s"),
    Key("kd", NUMBERS, "N s/m", None, "Cartesian damping K_d per task axis",
        "2 Λ_ii ω (critical)"),
    Key("ki", NUMBERS, "N/(m s)", None, "Cartesian integral gain K_i per task axis (any sign)",
        "K_p / (1 s)"),
    Key("integral_limit", NUMBERS, "m s", None, "anti-windup clamp |z_i| <= limit", "off"),
    Key("joint_damping", NUMBERS, "N m s/rad", None,
        "joint damping -B q̇ for the null space of redundant arms",
        "2·10/(M⁻¹)_ii if n > m, else 0"),
)
_OPTIMAL_KEYS = (
    Key("k_o", NUMBERS, "", None, "cost weight K_o per task axis", "10"),
    Key("alpha", NUMBERS, "1/s", None, "weight α of e in w = α e + ė", "10"),
    Key("gamma", NUMBERS, "1/s or 1", None, "gradient step γ per joint (unit: gamma_units)",
        "0.1 M_ii(home) / 0.05 kg m²"),
    Key("gamma_units", STR, "", "flow", "read γ as a flow gain or a per-sample step",
        choices=GAMMA_UNITS),
    Key("sensitivity", STR, "", "closed-loop", "sensitivity model (reduced: an ablation)",
        choices=SENSITIVITY_MODELS),
    Key("scheme", STR, "", "rk4", "sensitivity integration (finite-difference: reference)",
        choices=SCHEMES),
    Key("substeps", INT, "", 1, "RK4 steps of the sensitivities per control period"),
    Key("clamp_tau_o", BOOL, "", True, "keep τ_o within the torque bound"),
)
_IKPD_KEYS = (
    Key("joint_kp", NUMBERS, "N m/rad", None, "joint stiffness per joint", "ω² M_ii, ω = 30 rad/s"),
    Key("joint_kd", NUMBERS, "N m s/rad", None, "joint damping per joint", "2 ω M_ii"),
    Key("ik_gain", NUMBERS, "1/s", 20.0, "closed-loop IK gain per task axis"),
    Key("damping", NUMBER, "m", 0.01, "damping λ of the least squares"),
    Key("null_gain", NUMBERS, "1/s", None, "null-space posture gain per joint",
        "1 if n > m, else 0"),
)
_OSC_KEYS = (
    Key("kp", NUMBERS, "1/s²", None, "task stiffness per axis", "ω², ω = 25 rad/s"),
    Key("kd", NUMBERS, "1/s", None, "task damping per axis", "2 ω"),
    Key("null_kp", NUMBERS, "N m/rad", None, "null-space posture stiffness per joint",
        "ω_n² M_ii, ω_n = 5 rad/s"),
    Key("null_kd", NUMBERS, "N m s/rad", None, "null-space joint damping per joint",
        "2 ω_n M_ii"),
    Key("regularisation", NUMBER, "1/kg", 1e-3, "ε of the task inertia"),
)


def _times(table: dict[str, Any], factors: Mapping[str, float]) -> dict[str, Any]:
    """``table`` with each key of ``factors`` multiplied by its factor."""
    out = dict(table)
    for key, factor in factors.items():
        out[key] = (np.asarray(out[key], dtype=float) * factor).tolist()
    return out


def _bandwidth(kp: str, kd: str, *extra: str):
    """Scaling by a bandwidth factor s: stiffnesses by s², dampings (and ``extra``) by s."""
    return lambda t, s: _times(t, {kp: s * s, kd: s, **dict.fromkeys(extra, s)})


def _pid_defaults(robot: RobotModel) -> dict[str, Any]:
    gains = default_pid_gains(robot)
    return {"kp": gains.kp, "kd": gains.kd, "ki": gains.ki,
            "joint_damping": default_joint_damping(robot)}


def _pid_gains(robot: RobotModel, t: Mapping[str, Any]) -> PIDGains:
    return PIDGains.create(robot.m, t["kp"], t["kd"], t["ki"], t.get("integral_limit"))


def _make_pid(gravity: bool):
    def make(robot, t, ctx: BuildContext, name: str) -> Controller:
        return CartesianPID(robot, _pid_gains(robot, t), ctx.sample_time, ctx.torque_limit,
                            ctx.model, gravity_compensation=gravity,
                            joint_damping=t["joint_damping"], name=name)
    return make


def _optimal_defaults(robot: RobotModel) -> dict[str, Any]:
    gains = default_optimal_gains(robot)
    return {**_pid_defaults(robot), "k_o": gains.k_o, "alpha": gains.alpha,
            "gamma": gains.gamma, **{k.name: k.default for k in _OPTIMAL_KEYS
                                     if k.default is not None}}


def _make_optimal(robot, t, ctx: BuildContext, name: str) -> Controller:
    if not 1 <= int(t["substeps"]) <= MAX_SENSITIVITY_SUBSTEPS:
        raise GainError(f"sensitivity substeps = {t['substeps']!r} must be in "
                        f"1..{MAX_SENSITIVITY_SUBSTEPS}")
    optimal = OptimalGains.create(robot.m, robot.nv, t["k_o"], t["alpha"], t["gamma"],
                                  t["gamma_units"])
    return OnlineOptimalController(
        robot, _pid_gains(robot, t), optimal, ctx.sample_time, ctx.torque_limit, ctx.model,
        sensitivity=t["sensitivity"], scheme=t["scheme"], substeps=int(t["substeps"]),
        clamp_tau_o=t["clamp_tau_o"], joint_damping=t["joint_damping"], name=name)


def _ikpd_defaults(robot: RobotModel) -> dict[str, Any]:
    g = IKPDGains.from_bandwidth(robot)
    return {"joint_kp": g.kp, "joint_kd": g.kd, "ik_gain": g.ik_gain, "damping": g.damping,
            "null_gain": g.null_gain}


def _make_ikpd(robot, t, ctx: BuildContext, name: str) -> Controller:
    gains = IKPDGains.create(robot.m, robot.nv, t["joint_kp"], t["joint_kd"], t["ik_gain"],
                             t["damping"], t["null_gain"])
    return DifferentialIKPD(robot, gains, ctx.sample_time, ctx.torque_limit, ctx.model,
                            name=name)


def _osc_defaults(robot: RobotModel) -> dict[str, Any]:
    g = OSCGains.from_bandwidth(robot)
    return {"kp": g.kp, "kd": g.kd, "null_kp": g.null_kp, "null_kd": g.null_kd,
            "regularisation": g.regularisation}


def _make_osc(robot, t, ctx: BuildContext, name: str) -> Controller:
    gains = OSCGains.create(robot.m, robot.nv, t["kp"], t["kd"], t["null_kp"], t["null_kd"],
                            t["regularisation"])
    return OperationalSpaceController(robot, gains, ctx.sample_time, ctx.torque_limit,
                                      ctx.model, name=name)


def _pid_scale(t: dict[str, Any], s: float) -> dict[str, Any]:
    """The PID's bandwidth: K_p and K_i by s² (the integral time stays), K_d by s."""
    return _times(t, {"kp": s * s, "kd": s, "ki": s * s})

CONTROLLERS: dict[str, ControllerType] = {c.name: c for c in (
    ControllerType("pid", "Cartesian PID through J^T, no model (the paper's stabilising part "
                   "alone)", _PID_KEYS, ("pid",), _pid_defaults, _make_pid(False),
                   _pid_scale),
    ControllerType("pid+g", "Cartesian PID through J^T plus the model's gravity compensation "
                   "g(q)", _PID_KEYS, ("pid",), _pid_defaults, _make_pid(True), _pid_scale),
    ControllerType("pid+oc", "the paper's Cartesian PID plus on-line optimal control "
                   "(gradient flow)", _PID_KEYS + _OPTIMAL_KEYS, ("pid", "optimal"),
                   _optimal_defaults, _make_optimal, lambda t, s: _times(t, {"gamma": s})),
    ControllerType("ik+pd", "closed-loop differential IK (damped least squares) then joint "
                   "PD + g(q)", _IKPD_KEYS, (), _ikpd_defaults, _make_ikpd,
                   _bandwidth("joint_kp", "joint_kd", "ik_gain")),
    ControllerType("osc", "operational-space control (Khatib): task-space computed torque, "
                   "null-space posture", _OSC_KEYS, (), _osc_defaults, _make_osc,
                   _bandwidth("kp", "kd")),
)}
"""Every controller type, by name, in the order tables list them."""


def controller_type(name: str) -> ControllerType:
    """The registered type called ``name``.

    Raises:
        ConfigError: no such type (the closest name is suggested).
    """
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown controller type {name!r}; "
                          f"{suggest(str(name), CONTROLLERS, 'choose one of')}") from None


def build_controller(robot: RobotModel, table: Mapping[str, Any],
                     context: BuildContext | None = None) -> Controller:
    """A controller from a ``[[controllers]]``-style table (``type``, optional ``name``, gains).

    Raises:
        ConfigError: unknown type or key. GainError: invalid gains.
    """
    return controller_type(table.get("type", "pid+oc")).build(robot, table, context)
