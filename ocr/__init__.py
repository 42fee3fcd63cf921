"""ocr: on-line optimal control of robot manipulators for Cartesian tracking, without inverse
kinematics.

The package is layered, data flowing one way: ``robots`` (models and task definitions) →
``kinematics`` (task kinematics and derivatives) → ``control`` (controllers and their registry)
→ ``sim`` (plants and the closed loop) → ``checks`` (derivatives against finite differences) and
``experiments`` (configurations, runs, results) → ``studies`` and ``viz`` → ``cli``.

The names a library user needs are importable from here; they load on first use, so
``import ocr`` stays cheap::

    from ocr import load_robot, TaskKinematics, OnlineOptimalController, simulate
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ocr._version import __version__
from ocr.exceptions import OcrError

_LAZY = {
    "RobotModel": "ocr.robots", "RobotRef": "ocr.robots", "load_robot": "ocr.robots",
    "TaskKinematics": "ocr.kinematics",
    "Controller": "ocr.control", "Target": "ocr.control", "CartesianPID": "ocr.control",
    "OnlineOptimalController": "ocr.control", "PIDGains": "ocr.control",
    "OptimalGains": "ocr.control", "CONTROLLERS": "ocr.control.registry",
    "build_controller": "ocr.control.registry",
    "DifferentialIKPD": "ocr.control.baselines", "IKPDGains": "ocr.control.baselines",
    "OperationalSpaceController": "ocr.control.baselines", "OSCGains": "ocr.control.baselines",
    "Plant": "ocr.sim", "Encoder": "ocr.sim", "Friction": "ocr.sim", "Mismatch": "ocr.sim",
    "SimResult": "ocr.sim", "simulate": "ocr.sim", "make_trajectory": "ocr.sim",
    "ExperimentConfig": "ocr.experiments.config", "load_config": "ocr.experiments.config",
    "parse_config": "ocr.experiments.config", "default_config": "ocr.experiments.presets",
    "paper_config": "ocr.experiments.presets", "run_experiment": "ocr.experiments.runner",
    "save_experiment": "ocr.experiments.runner", "summarize": "ocr.experiments.summary",
}

__all__ = ["OcrError", "__version__", "CONTROLLERS", "CartesianPID", "Controller",
           "DifferentialIKPD", "Encoder", "ExperimentConfig", "Friction", "IKPDGains", "Mismatch",
           "OSCGains", "OnlineOptimalController", "OperationalSpaceController", "OptimalGains",
           "PIDGains", "Plant", "RobotModel", "RobotRef", "SimResult", "Target", "TaskKinematics",
           "build_controller", "default_config", "load_config", "load_robot", "make_trajectory",
           "paper_config", "parse_config", "run_experiment", "save_experiment", "simulate",
           "summarize"]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from ocr.control import (
        CartesianPID,
        Controller,
        OnlineOptimalController,
        OptimalGains,
        PIDGains,
        Target,
    )
    from ocr.control.baselines import (
        DifferentialIKPD,
        IKPDGains,
        OperationalSpaceController,
        OSCGains,
    )
    from ocr.control.registry import CONTROLLERS, build_controller
    from ocr.experiments.config import ExperimentConfig, load_config, parse_config
    from ocr.experiments.presets import default_config, paper_config
    from ocr.experiments.runner import run_experiment, save_experiment
    from ocr.experiments.summary import summarize
    from ocr.kinematics import TaskKinematics
    from ocr.robots import RobotModel, RobotRef, load_robot
    from ocr.sim import (  # type: ignore[no-redef]  # (the function, not ocr.sim.simulate)
        Encoder,
        Friction,
        Mismatch,
        Plant,
        SimResult,
        make_trajectory,
        simulate,
    )


def __getattr__(name: str):
    """Load a public name from its module on first use."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ocr' has no attribute {name!r}")
