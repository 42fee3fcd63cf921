"""The virtual study keys that scale a controller: ``optimal.gamma_scale`` (γ times a factor) and
the gain scale (the main gains times a factor), on the arm's defaults when the file gives none."""

from __future__ import annotations

import json
from functools import cache

import numpy as np

from ocr.control.registry import CONTROLLERS
from ocr.experiments.config import parse_config
from ocr.experiments.schema import default
from ocr.experiments.toml_writer import dumps_toml

__all__ = ["scaled_gains", "scaled_gamma"]


@cache
def _default_gamma(robot_table: str) -> tuple[float, ...]:
    gamma = CONTROLLERS["pid+oc"].effective(_robot(robot_table), {"update": "gradient"})["gamma"]
    return tuple(float(g) for g in gamma)


def scaled_gamma(data: dict, ctrl: dict, scale: float, source: str) -> list[float] | float:
    """The run's γ scaled by ``scale`` (the controller's, the base's, else the arm's default)."""
    gamma = ctrl.get("gamma", data.get("optimal", {}).get("gamma"))
    if gamma is None:
        robot = parse_config(dumps_toml(data), source=source).robot
        gamma = list(_default_gamma(json.dumps(robot, sort_keys=True)))
    scaled = np.asarray(gamma, dtype=float) * scale
    return scaled.tolist() if scaled.ndim else float(scaled)


@cache
def _robot(robot_table: str):
    from ocr.experiments.runner import build_robot

    return build_robot(parse_config(dumps_toml({"robot": json.loads(robot_table)}),
                                    source="[robot]"))


def scaled_gains(data: dict, ctrl: dict, scale: float, source: str) -> dict:
    """The run's controller with its main gains scaled (its complete table on the arm and its
    task: shared tables merged, defaults filled; an orientation or pose task's rotational gains
    too)."""
    from ocr.experiments.runner import build_task, initial_configuration

    config = parse_config(dumps_toml(data), source=source)
    spec = config.controllers[0]
    ctype = CONTROLLERS[spec["type"]]
    robot = _robot(json.dumps(config.robot, sort_keys=True))
    q0 = initial_configuration(robot, config.robot)
    task = build_task(config, robot) if config.robot.get("task", "position") != "position" \
        else None
    sample_time = float(config.control.get("sample_time", default("control.sample_time")))
    return {"name": spec["name"], "type": spec["type"],
            **ctype.scaled(robot, spec, scale, q0, task, sample_time)}
