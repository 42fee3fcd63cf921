"""Plants and encoders built from configuration tables, with the schema's defaults
(:mod:`ocr.experiments.schema`). Controllers come from the registry:
:func:`ocr.control.registry.build_controller`.
"""

from __future__ import annotations

from typing import Any

from ocr.backend import BACKENDS
from ocr.exceptions import ConfigError
from ocr.experiments.schema import default
from ocr.robots.model import RobotModel
from ocr.sim.mismatch import Mismatch
from ocr.sim.mujoco_plant import MujocoPlant
from ocr.sim.plant import Encoder, Friction, JointLimits, Plant

__all__ = ["describe_plant", "make_encoder", "make_plant", "run_backend"]


def make_plant(robot: RobotModel, table: dict[str, Any], backend: str = "auto"
               ) -> Plant | MujocoPlant:
    """The simulated robot from a ``[plant]`` table: its engine, mismatch, friction, end stops
    or MuJoCo limits, URDF damping and substeps. The controller's model is never touched: the
    mismatch applies to the plant only. ``backend`` is the Pinocchio plant's
    (:class:`~ocr.sim.plant.Plant`).

    Raises:
        ConfigError: options that do not fit the engine, or MuJoCo not installed.
    """
    mismatch = Mismatch(**table.get("mismatch", {}))
    friction_table = table.get("friction")
    friction = Friction(**friction_table).for_efforts(robot.effort_limit) if friction_table \
        else None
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
                 urdf_damping=damping, backend=backend)


def make_encoder(table: dict[str, Any]) -> Encoder:
    """The measurement model from a ``[plant]`` table's ``encoder`` entry."""
    return Encoder(**table.get("encoder", {}))


def describe_plant(table: dict[str, Any]) -> str:
    """One line naming the simulator of a ``[plant]`` table and its options that are on, e.g.
    ``"mujoco (RK4, 2 substeps, URDF joint limits)"`` or ``"pinocchio (ocr's ABA, RK4,
    1 substep, friction)"`` (substeps: integration steps per control period), for the header
    of a run."""
    engine = table.get("engine", default("plant.engine"))
    substeps = int(table.get("substeps", default("plant.substeps")))
    parts = [f"{substeps} substep{'s' if substeps != 1 else ''}"]
    if engine == "mujoco":
        options = table.get("mujoco", {})
        parts.insert(0, str(options.get("integrator", default("plant.mujoco.integrator"))))
        if options.get("joint_limits", default("plant.mujoco.joint_limits")):
            parts.append("URDF joint limits")
    else:
        parts[:0] = ["ocr's ABA", "RK4"]
        if table.get("joint_limits") is not None:
            parts.append("end stops")
    if Mismatch(**table.get("mismatch", {})).active:
        parts.append("mismatch")
    if table.get("friction"):
        parts.append("friction")
    if table.get("urdf_damping", default("plant.urdf_damping")):
        parts.append("URDF damping")
    if table.get("encoder"):
        parts.append("encoder")
    return f"{engine} ({', '.join(parts)})"


def run_backend(control: dict[str, Any], source: str, backend: str | None = None) -> str:
    """The run's backend: ``backend``, else the ``[control]`` table's ``backend`` (of the file
    ``source``); checked, in one line.

    Raises:
        ConfigError: not one of :data:`ocr.backend.BACKENDS`.
    """
    value = control.get("backend", default("control.backend")) if backend is None else backend
    if value not in BACKENDS:
        where = "backend" if backend is not None else f"{source}: [control] backend"
        raise ConfigError(f"{where} = {value!r} must be one of {', '.join(BACKENDS)}")
    return str(value)
