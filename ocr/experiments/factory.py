"""Controllers, plants and encoders built from configuration tables.

Controllers come from the registry (:mod:`ocr.control.registry`), which fills the gains a
table leaves out with the arm-scaled defaults; plant options take the schema's defaults
(:mod:`ocr.experiments.schema`).
"""

from __future__ import annotations

from typing import Any

import pinocchio as pin

from ocr.control import Controller
from ocr.control.registry import BuildContext, build_controller
from ocr.exceptions import ConfigError
from ocr.experiments.schema import default
from ocr.robots.model import RobotModel
from ocr.sim.mismatch import Mismatch
from ocr.sim.mujoco_plant import MujocoPlant
from ocr.sim.plant import Encoder, Friction, JointLimits, Plant

__all__ = ["make_controller", "make_encoder", "make_plant"]


def make_controller(robot: RobotModel, spec: dict[str, Any], *, sample_time: float = 1e-3,
                    torque_limit: float | list[float] | None = None,
                    model: pin.Model | None = None) -> Controller:
    """A controller from a ``[[controllers]]`` table (see :func:`~ocr.control.registry.
    build_controller`).

    Args:
        robot: The arm and task.
        spec: Table with ``type`` (a registered type), an optional ``name`` and gains; missing
            gains take the arm-scaled defaults.
        sample_time: Control period [s].
        torque_limit: Torque bound [N m] (scalar or per joint); default the effort limits.
        model: The controller's own model (default the robot's).

    Raises:
        ConfigError: unknown type or key. GainError: invalid gains.
    """
    return build_controller(robot, spec, BuildContext(sample_time, torque_limit, model))


def make_plant(robot: RobotModel, table: dict[str, Any]) -> Plant | MujocoPlant:
    """The simulated robot from a ``[plant]`` table: its engine, mismatch, friction, end stops
    or MuJoCo limits, URDF damping and substeps. The controller's model is never touched: the
    mismatch applies to the plant only.

    Raises:
        ConfigError: options that do not fit the engine, or MuJoCo not installed.
    """
    mismatch = Mismatch(**table.get("mismatch", {}))
    friction_table = table.get("friction")
    friction = Friction(**friction_table) if friction_table else None
    substeps = int(table.get("substeps", default("plant.substeps")))
    damping = bool(table.get("urdf_damping", default("plant.urdf_damping")))
    stops = table.get("joint_limits")
    if table.get("engine", default("plant.engine")) == "mujoco":
        if stops is not None:
            raise ConfigError("[plant] joint_limits (spring end stops) is for the pinocchio "
                              "engine; MuJoCo enforces the URDF limits itself (turn them off "
                              "with [plant.mujoco] joint_limits = false)")
        options = table.get("mujoco", {})
        return MujocoPlant(robot, mismatch=mismatch, substeps=substeps, friction=friction,
                           joint_limits=bool(options.get(
                               "joint_limits", default("plant.mujoco.joint_limits"))),
                           urdf_damping=damping,
                           integrator=options.get("integrator", default("plant.mujoco.integrator")))
    if table.get("mujoco"):
        raise ConfigError("[plant.mujoco] options need [plant] engine = \"mujoco\"")
    model = mismatch.apply(robot.model) if mismatch.active else robot.model
    return Plant(model, substeps=substeps, friction=friction,
                 joint_limits=JointLimits(**stops) if stops is not None else None,
                 urdf_damping=damping)


def make_encoder(table: dict[str, Any]) -> Encoder:
    """The measurement model from a ``[plant]`` table's ``encoder`` entry."""
    return Encoder(**table.get("encoder", {}))
