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
from ocr.experiments.schema import default
from ocr.robots.model import RobotModel
from ocr.sim.mismatch import Mismatch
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


def make_plant(robot: RobotModel, table: dict[str, Any]) -> Plant:
    """The simulated robot from a ``[plant]`` table (mismatch, friction, joint_limits,
    substeps)."""
    mismatch = Mismatch(**table.get("mismatch", {}))
    model = mismatch.apply(robot.model) if mismatch.active else robot.model
    friction = table.get("friction")
    stops = table.get("joint_limits")
    return Plant(model, substeps=int(table.get("substeps", default("plant.substeps"))),
                 friction=Friction(**friction) if friction else None,
                 joint_limits=JointLimits(**stops) if stops is not None else None)


def make_encoder(table: dict[str, Any]) -> Encoder:
    """The measurement model from a ``[plant]`` table's ``encoder`` entry."""
    return Encoder(**table.get("encoder", {}))
