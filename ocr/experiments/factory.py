"""Controllers, plants and trajectories built from configuration tables.

Gains missing from a table take the defaults of :mod:`ocr.control.defaults`, scaled to the arm.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ocr.control import CartesianPID, Controller, OnlineOptimalController, OptimalGains, PIDGains
from ocr.control.defaults import (
    default_joint_damping,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.exceptions import ConfigError
from ocr.robots.model import RobotModel
from ocr.sim.mismatch import Mismatch
from ocr.sim.plant import Encoder, Friction, JointLimits, Plant

__all__ = ["CONTROLLER_TYPES", "make_controller", "make_encoder", "make_plant"]

CONTROLLER_TYPES = ("pid", "pid+g", "pid+oc", "ik+pd", "osc")


def _pid_gains(robot: RobotModel, spec: dict[str, Any]) -> PIDGains:
    base = default_pid_gains(robot)
    return PIDGains.create(robot.m, spec.get("kp", base.kp), spec.get("kd", base.kd),
                           spec.get("ki", base.ki), spec.get("integral_limit"))


def _optimal_gains(robot: RobotModel, spec: dict[str, Any]) -> OptimalGains:
    base = default_optimal_gains(robot)
    return OptimalGains.create(robot.m, robot.nv, spec.get("k_o", base.k_o),
                               spec.get("alpha", base.alpha), spec.get("gamma", base.gamma),
                               spec.get("gamma_units", "flow"))


def make_controller(robot: RobotModel, spec: dict[str, Any], *, sample_time: float = 1e-3,
                    torque_limit=None, model: pin.Model | None = None) -> Controller:
    """A controller from a ``[[controllers]]`` table.

    Args:
        robot: The arm and task.
        spec: Table with ``type`` (one of :data:`CONTROLLER_TYPES`), an optional ``name`` and
            gains; missing gains take the arm-scaled defaults.
        sample_time: Control period [s].
        torque_limit: Torque bound [N m] (scalar or per joint); default the effort limits.
        model: The controller's own model (default the robot's).

    Raises:
        ConfigError: unknown type. GainError: invalid gains.
    """
    kind = spec.get("type", "pid+oc")
    common = {"sample_time": sample_time, "torque_limit": torque_limit, "model": model}
    damping = spec.get("joint_damping", None)
    if kind in ("pid", "pid+g", "pid+oc") and damping is None:
        damping = default_joint_damping(robot)
    if kind in ("pid", "pid+g"):
        ctrl: Controller = CartesianPID(robot, _pid_gains(robot, spec),
                                        gravity_compensation=kind == "pid+g",
                                        joint_damping=damping, **common)
    elif kind == "pid+oc":
        ctrl = OnlineOptimalController(
            robot, _pid_gains(robot, spec), _optimal_gains(robot, spec),
            sensitivity=spec.get("sensitivity", "closed-loop"), scheme=spec.get("scheme", "rk4"),
            substeps=int(spec.get("substeps", 1)), clamp_tau_o=spec.get("clamp_tau_o", True),
            joint_damping=damping, **common)
    elif kind in ("ik+pd", "osc"):
        ctrl = _baseline(robot, kind, spec, common)
    else:
        raise ConfigError(f"unknown controller type {kind!r}; choose one of "
                          f"{', '.join(CONTROLLER_TYPES)}")
    ctrl.name = str(spec.get("name", kind))
    return ctrl


def _baseline(robot: RobotModel, kind: str, spec: dict[str, Any], common: dict) -> Controller:
    from ocr.control.baselines import (
        DifferentialIKPD,
        IKPDGains,
        OperationalSpaceController,
        OSCGains,
    )

    inertia = np.diag(pin.crba(robot.model, robot.model.createData(), robot.q_home)).copy()
    if kind == "ik+pd":
        omega = 30.0  # joint-space bandwidth [rad/s]
        gains = IKPDGains.create(
            robot.m, robot.nv, spec.get("joint_kp", inertia * omega**2),
            spec.get("joint_kd", 2.0 * inertia * omega), spec.get("ik_gain", 20.0),
            spec.get("damping", 0.01), spec.get("null_gain", 1.0 if robot.nv > robot.m else 0.0))
        return DifferentialIKPD(robot, gains, **common)
    omega = 25.0
    gains = OSCGains.create(robot.m, robot.nv, spec.get("kp", omega**2),
                            spec.get("kd", 2 * omega), spec.get("null_kp", inertia * 25.0),
                            spec.get("null_kd", inertia * 10.0),
                            spec.get("regularization", 1e-3))
    return OperationalSpaceController(robot, gains, **common)


def make_plant(robot: RobotModel, table: dict[str, Any]) -> Plant:
    """The simulated robot from a ``[plant]`` table (mismatch, friction, joint_limits,
    substeps)."""
    mismatch = Mismatch(**table.get("mismatch", {}))
    model = mismatch.apply(robot.model) if mismatch.active else robot.model
    friction = table.get("friction")
    stops = table.get("joint_limits")
    return Plant(model, substeps=int(table.get("substeps", 4)),
                 friction=Friction(**friction) if friction else None,
                 joint_limits=JointLimits(**stops) if stops is not None else None)


def make_encoder(table: dict[str, Any]) -> Encoder:
    """The measurement model from a ``[plant]`` table's ``encoder`` entry."""
    return Encoder(**table.get("encoder", {}))
