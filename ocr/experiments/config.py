"""Experiment configuration files (TOML): parsing, validation, and defaults.

A configuration names the robot and its task, the controllers to compare (each with its gains),
the trajectory, the duration and rates, the plant options and the output folder. Unknown keys
are refused with the closest valid key suggested, so a typo never silently falls back to a
default.
"""

from __future__ import annotations

import difflib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ocr.exceptions import ConfigError
from ocr.experiments.config_types import check_types

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["CONTROLLER_KEYS", "ExperimentConfig", "load_config", "parse_config"]

PID_KEYS = {"kp", "kd", "ki", "integral_limit", "joint_damping"}
OC_KEYS = {"k_o", "alpha", "gamma", "gamma_units", "sensitivity", "scheme", "substeps",
           "clamp_tau_o"}
BASELINE_KEYS = {"ik_gain", "damping", "joint_kp", "joint_kd", "null_gain", "null_kp",
                 "null_kd", "regularization"}
CONTROLLER_KEYS = {"name", "type"} | PID_KEYS | OC_KEYS | BASELINE_KEYS
PID_TYPES = ("pid", "pid+g", "pid+oc")  # the controllers that take the shared [pid] gains
_SCHEMA: dict[str, set[str]] = {
    "experiment": {"name", "description", "duration"},
    "robot": {"name", "path", "frame", "axes", "lock", "q0", "q0_deg", "gravity"},
    "control": {"sample_time", "torque_limit"},
    "pid": PID_KEYS,
    "optimal": OC_KEYS,
    "trajectory": None,  # validated by ocr.sim.trajectories.make_trajectory
    "plant": {"substeps", "mismatch", "friction", "encoder", "joint_limits", "seed", "strict"},
    "output": {"dir", "plots"},
    "controllers": None,
}
_NESTED = {
    ("plant", "mismatch"): {"mass", "inertia", "com", "seed", "distribution"},
    ("plant", "friction"): {"viscous", "coulomb", "v_eps"},
    ("plant", "joint_limits"): {"stiffness", "damping"},
    ("plant", "encoder"): {"counts_per_rev", "position_noise", "velocity_noise",
                           "velocity_from_positions"},
}


def _check_keys(table: dict, allowed: set[str], where: str, source: str) -> None:
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}?" if close else \
                f"valid keys: {', '.join(sorted(allowed))}"
            raise ConfigError(f"{source}: unknown key {key!r} in [{where}]; {hint}")


@dataclass(frozen=True)
class ExperimentConfig:
    """A validated experiment.

    Attributes:
        name: Experiment name.
        duration: Simulated time [s].
        robot: The ``[robot]`` table (``name`` or ``path`` resolved to an absolute path).
        control: The ``[control]`` table: ``sample_time`` [s], ``torque_limit`` [N m].
        controllers: One table per controller, with the shared ``[pid]`` and ``[optimal]``
            gains merged in (the controller's own keys win).
        trajectory: The ``[trajectory]`` table.
        plant: The ``[plant]`` table.
        output: The ``[output]`` table.
        text: The configuration's TOML text, saved with the results.
        source: Where it came from.
    """

    name: str
    duration: float
    robot: dict[str, Any]
    control: dict[str, Any]
    controllers: tuple[dict[str, Any], ...]
    trajectory: dict[str, Any]
    plant: dict[str, Any] = field(default_factory=dict)
    output: dict[str, Any] = field(default_factory=dict)
    text: str = ""
    source: str = "<config>"

    @property
    def robot_ref(self) -> str:
        """Built-in name or URDF path of the robot."""
        return str(self.robot.get("path") or self.robot["name"])


def parse_config(text: str, source: str = "<config>", base_dir: Path | None = None
                 ) -> ExperimentConfig:
    """Parse and validate TOML text.

    Args:
        text: The TOML document.
        source: Its name, for messages.
        base_dir: Folder against which a relative ``robot.path`` resolves.

    Raises:
        ConfigError: bad TOML, unknown keys, missing or ill-typed values.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc}); fix the syntax") from None
    _check_keys(data, set(_SCHEMA), "top level", source)
    for table, allowed in _SCHEMA.items():
        value = data.get(table, {})
        if table == "controllers":
            continue
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: [{table}] must be a table")
        if allowed is not None:
            _check_keys(value, allowed, table, source)
    for (table, key), allowed in _NESTED.items():
        sub = data.get(table, {}).get(key, {})
        if not isinstance(sub, dict):
            raise ConfigError(f"{source}: {table}.{key} must be a table")
        _check_keys(sub, allowed, f"{table}.{key}", source)
    check_types(data, source)

    robot = dict(data.get("robot", {}))
    if not robot.get("name") and not robot.get("path"):
        raise ConfigError(f"{source}: [robot] needs name (a built-in) or path (a URDF file)")
    if robot.get("path") and base_dir is not None:
        robot["path"] = str((base_dir / robot["path"]).resolve())

    controllers = data.get("controllers") or [{"type": "pid+oc"}]
    if not isinstance(controllers, list) or not all(isinstance(c, dict) for c in controllers):
        raise ConfigError(f"{source}: [[controllers]] must be an array of tables")
    merged = []
    names = set()
    for i, ctrl in enumerate(controllers):
        _check_keys(ctrl, CONTROLLER_KEYS, f"controllers #{i + 1}", source)
        kind = ctrl.get("type", "pid+oc")
        entry = dict(data.get("pid", {})) if kind in PID_TYPES else {}
        if kind == "pid+oc":
            entry |= data.get("optimal", {})
        entry |= ctrl
        entry["type"] = kind
        entry.setdefault("name", kind)
        if entry["name"] in names:
            raise ConfigError(f"{source}: two controllers are named {entry['name']!r}; "
                              "give each a distinct name")
        names.add(entry["name"])
        merged.append(entry)

    experiment = data.get("experiment", {})
    duration = experiment.get("duration", 10.0)
    if not isinstance(duration, (int, float)) or not duration > 0:
        raise ConfigError(f"{source}: experiment.duration must be a positive number of seconds")
    return ExperimentConfig(
        name=str(experiment.get("name", Path(source).stem)), duration=float(duration),
        robot=robot, control=dict(data.get("control", {})), controllers=tuple(merged),
        trajectory=dict(data.get("trajectory", {"type": "circle"})),
        plant=dict(data.get("plant", {})), output=dict(data.get("output", {})),
        text=text, source=source,
    )


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a configuration file.

    Raises:
        ConfigError: the file is missing, unreadable or invalid.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file; check the path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None
    return parse_config(text, source=str(path), base_dir=path.parent)
