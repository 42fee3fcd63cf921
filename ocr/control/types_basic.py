"""The controller types without an optimiser: the Cartesian PID (the paper's stabilising part),
PID with gravity compensation, and the baselines (differential IK + joint PD, operational-space
control). Registered by :mod:`ocr.control.registry`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ocr.control.base import Controller
from ocr.control.baselines import DifferentialIKPD, IKPDGains, OperationalSpaceController, OSCGains
from ocr.control.constants import SAMPLE_TIME
from ocr.control.controller_type import BuildContext, ControllerType, bandwidth_scale, times
from ocr.control.defaults import default_joint_damping, default_pid_gains, task_size
from ocr.control.gains import PIDGains
from ocr.control.pid import CartesianPID
from ocr.keys import GAIN, NUMBER, NUMBERS, STR, Key
from ocr.kinematics.tasks import Task
from ocr.robots.model import RobotModel

__all__ = ["BASIC_TYPES", "PID_KEYS", "pid_defaults", "pid_gains", "pid_scale"]

PID_KEYS = (
    Key("kp", GAIN, "N/m", None, "Cartesian stiffness K_p per task axis, or a symmetric "
        "positive definite matrix", "Λ_ii(q0) ω², ω = 25 rad/s (Λ(q0) ω² with pd_shape full)"),
    Key("kd", GAIN, "N s/m", None, "Cartesian damping K_d per task axis, or a matrix",
        "2 Λ_ii ω (critical; 2 Λ ω with pd_shape full)"),
    Key("ki", GAIN, "N/(m s)", None, "Cartesian integral gain K_i per task axis (any sign), "
        "or a matrix", "K_p / (1 s); 0 with the gauss-newton update"),
    Key("pd_shape", STR, "", "auto", "form of the default K_p, K_d, K_i: diagonal from "
        "Λ_ii(q0), full from the matrix Λ(q0), or auto: diagonal unless that one is unstable "
        "as sampled at the sample time", choices=("auto", "diagonal", "full")),
    Key("integral_limit", NUMBERS, "m s", None, "anti-windup clamp |z_i| <= limit", "off"),
    Key("joint_damping", NUMBERS, "N m s/rad", None,
        "joint damping -B q̇ for the null space of redundant arms",
        "2·10/(M⁻¹(q0))_ii if n > m, else 0; 0 with the null-space term on a task with "
        "rotational axes"),
)
"""Keys of the Cartesian PID, shared by every type built on it (the ``[pid]`` table)."""

_IKPD_KEYS = (
    Key("joint_kp", NUMBERS, "N m/rad", None, "joint stiffness per joint",
        "ω² M_ii(q0), ω = 30 rad/s"),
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
        "ω_n² M_ii(q0), ω_n = 5 rad/s"),
    Key("null_kd", NUMBERS, "N m s/rad", None, "null-space joint damping per joint",
        "2 ω_n M_ii"),
    Key("regularisation", NUMBER, "1/kg", 1e-3, "ε of the task inertia"),
)


def pid_defaults(robot: RobotModel, q0: np.ndarray, integral: bool = True,
                 task: Task | None = None, sample_time: float = SAMPLE_TIME,
                 shape: str = "auto") -> dict[str, Any]:
    """The PID's defaults at q0 for the task's axes (``integral``: K_i = K_p / 1 s, else 0) at
    the control period ``sample_time`` [s]; ``shape`` is the PD's form
    (:func:`ocr.control.defaults.pd_shape`)."""
    gains = default_pid_gains(robot, integral_time=1.0 if integral else None, q=q0, task=task,
                              sample_time=sample_time, shape=shape)
    return {"kp": gains.kp, "kd": gains.kd, "ki": gains.ki,
            "joint_damping": default_joint_damping(robot, q=q0, task=task)}


def pid_gains(robot: RobotModel, t: Mapping[str, Any], task: Task | None = None) -> PIDGains:
    """The PID gains of a complete table, for the task's axes (default the robot's)."""
    return PIDGains.create(task_size(robot, task), t["kp"], t["kd"], t["ki"],
                           t.get("integral_limit"))


def pid_scale(t: dict[str, Any], s: float) -> dict[str, Any]:
    """The PID's bandwidth: K_p and K_i by s² (the integral time stays), K_d by s."""
    return times(t, {"kp": s * s, "kd": s, "ki": s * s})


def _pid_defaults(robot: RobotModel, q0: np.ndarray, given, task, sample_time: float
                  ) -> dict[str, Any]:
    return pid_defaults(robot, q0, task=task, sample_time=sample_time,
                        shape=given.get("pd_shape", "auto"))


def _make_pid(gravity: bool):
    def make(robot, t, ctx: BuildContext, name: str) -> Controller:
        return CartesianPID(robot, pid_gains(robot, t, ctx.task), ctx.sample_time,
                            ctx.torque_limit, ctx.model, gravity_compensation=gravity,
                            joint_damping=t["joint_damping"], name=name, task=ctx.task,
                            backend=ctx.backend)
    return make


def _ikpd_defaults(robot: RobotModel, q0: np.ndarray, _given, task, _sample_time
                   ) -> dict[str, Any]:
    g = IKPDGains.from_bandwidth(robot, q=q0, task=task)
    return {"joint_kp": g.kp, "joint_kd": g.kd, "ik_gain": g.ik_gain, "damping": g.damping,
            "null_gain": g.null_gain}


def _make_ikpd(robot, t, ctx: BuildContext, name: str) -> Controller:
    gains = IKPDGains.create(task_size(robot, ctx.task), robot.nv, t["joint_kp"],
                             t["joint_kd"], t["ik_gain"], t["damping"], t["null_gain"])
    return DifferentialIKPD(robot, gains, ctx.sample_time, ctx.torque_limit, ctx.model,
                            name=name, task=ctx.task)


def _osc_defaults(robot: RobotModel, q0: np.ndarray, _given, task, _sample_time
                  ) -> dict[str, Any]:
    g = OSCGains.from_bandwidth(robot, q=q0, task=task)
    return {"kp": g.kp, "kd": g.kd, "null_kp": g.null_kp, "null_kd": g.null_kd,
            "regularisation": g.regularisation}


def _make_osc(robot, t, ctx: BuildContext, name: str) -> Controller:
    gains = OSCGains.create(task_size(robot, ctx.task), robot.nv, t["kp"], t["kd"],
                            t["null_kp"], t["null_kd"], t["regularisation"])
    return OperationalSpaceController(robot, gains, ctx.sample_time, ctx.torque_limit,
                                      ctx.model, name=name, task=ctx.task)


BASIC_TYPES = (
    ControllerType("pid", "Cartesian PID through J^T, no model (the paper's stabilising part "
                   "alone)", PID_KEYS, ("pid",), _pid_defaults,
                   _make_pid(False), pid_scale),
    ControllerType("pid+g", "Cartesian PID through J^T plus the model's gravity compensation "
                   "g(q)", PID_KEYS, ("pid",), _pid_defaults,
                   _make_pid(True), pid_scale),
    ControllerType("ik+pd", "closed-loop differential IK (damped least squares) then joint "
                   "PD + g(q)", _IKPD_KEYS, (), _ikpd_defaults, _make_ikpd,
                   bandwidth_scale("joint_kp", "joint_kd", "ik_gain")),
    ControllerType("osc", "operational-space control (Khatib): task-space computed torque, "
                   "null-space posture", _OSC_KEYS, (), _osc_defaults, _make_osc,
                   bandwidth_scale("kp", "kd")),
)
"""The types without an optimiser, in table order."""
