"""Experiment configuration files (TOML): parsing, validation, and defaults.

A configuration names the robot and its task, the controllers to compare (each with its gains),
the trajectory, the duration and rates, the plant options and the output folder. Unknown keys
are refused with the closest valid key suggested, so a typo never silently falls back to a
default.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ocr.control.registry import CONTROLLERS, controller_type
from ocr.exceptions import ConfigError
from ocr.experiments.schema import check_document, check_table, controller_keys, default
from ocr.keys import suggest
from ocr.sim.budget import check_duration

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ExperimentConfig", "load_config", "parse_config", "select_controllers", "tomllib"]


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
        experiment: The ``[experiment]`` table.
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
    experiment: dict[str, Any] = field(default_factory=dict)
    text: str = ""
    source: str = "<config>"

    @property
    def robot_ref(self) -> str:
        """Built-in name or URDF path of the robot."""
        return str(self.robot.get("path") or self.robot["name"])

    @property
    def max_samples(self) -> int | None:
        """The ``[experiment] max_samples`` cap on a run's samples, or None for the default."""
        value = self.experiment.get("max_samples")
        return None if value is None else int(value)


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
    check_document(data, source)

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
        where = f"controllers #{i + 1}"
        kind = ctrl.get("type", "pid+oc")
        if kind not in CONTROLLERS:
            try:
                controller_type(kind)
            except ConfigError as exc:
                raise ConfigError(f"{source}: [{where}] {exc}") from None
        check_table(ctrl, controller_keys(kind), where, source)
        entry: dict[str, Any] = {}
        for table in CONTROLLERS[kind].shared_tables:
            entry |= data.get(table, {})
        entry |= ctrl
        entry["type"] = kind
        entry.setdefault("name", kind)
        if entry["name"] in names:
            raise ConfigError(f"{source}: two controllers are named {entry['name']!r}; "
                              "give each a distinct name")
        names.add(entry["name"])
        merged.append(entry)

    experiment = data.get("experiment", {})
    duration = experiment.get("duration", default("experiment.duration"))
    duration = check_duration(duration, f"{source}: experiment.duration")
    return ExperimentConfig(
        name=str(experiment.get("name", Path(source).stem)), duration=float(duration),
        robot=robot, control=dict(data.get("control", {})), controllers=tuple(merged),
        trajectory=dict(data.get("trajectory", {"type": "circle"})),
        plant=dict(data.get("plant", {})), output=dict(data.get("output", {})),
        experiment=dict(experiment), text=text, source=source,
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


def select_controllers(config: ExperimentConfig, wanted: Sequence[str]
                       ) -> tuple[ExperimentConfig, list[str]]:
    """The configuration with only the controllers ``wanted`` (``ocr run FILE --controller``).

    Each word picks, in the order given, the file's controller of that name, else every one of
    the file's controllers of that type; a registered type the file does not have is added with
    its type's defaults and the file's shared tables (``[pid]``, ``[optimal]``), as a
    ``[[controllers]]`` table ``type = "..."`` in the file would be.

    Args:
        config: The file's configuration.
        wanted: Controller names or types.

    Returns:
        The configuration, and one line per controller that was added, saying so.

    Raises:
        ConfigError: a word that is neither a controller of the file nor a registered type (the
            message lists what the file has), or no word at all.
    """
    have = {c["name"]: c for c in config.controllers}
    listed = ", ".join(f"{n} ({c['type']})" if n != c["type"] else n for n, c in have.items())
    if not wanted:
        raise ConfigError(f"--controller names no controller; {config.source} has {listed}")
    chosen: dict[str, dict[str, Any]] = {}
    added: list[str] = []
    data: dict[str, Any] | None = None
    for word in wanted:
        matches = [have[word]] if word in have else \
            [c for c in config.controllers if c["type"] == word]
        if not matches and word in CONTROLLERS:
            if data is None:
                data = tomllib.loads(config.text) if config.text else {}
            entry: dict[str, Any] = {}
            for table in CONTROLLERS[word].shared_tables:
                entry |= data.get(table, {})
            matches = [{**entry, "type": word, "name": word}]
            shared = [f"[{t}]" for t in CONTROLLERS[word].shared_tables if data.get(t)]
            added.append(f"{word}: not in {config.source}; added with its type's defaults"
                         + (f" and the file's {', '.join(shared)}" if shared else ""))
        if not matches:
            raise ConfigError(
                f"--controller {word!r} is neither a controller of {config.source} ({listed}) "
                f"nor a controller type; {suggest(word, [*have, *CONTROLLERS], 'choose among')}")
        for entry in matches:
            chosen.setdefault(entry["name"], entry)
    return dataclasses.replace(config, controllers=tuple(chosen.values())), added
