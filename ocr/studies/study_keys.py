"""What a study file may name: dotted keys into the experiment, controllers, and how values are
set and hashed. Shared by the study reader (:mod:`ocr.studies.study_file`) and the expansion
into runs (:mod:`ocr.studies.study`)."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np

from ocr.control.registry import CONTROLLERS
from ocr.exceptions import ConfigError
from ocr.experiments.schema import FREE_TABLES, SCHEMA, TABLES, shared_table_keys
from ocr.keys import suggest

__all__ = ["DISTRIBUTIONS", "DOTTED_KEYS", "GAIN_SCALE", "GAMMA_SCALE", "STUDY_KEYS",
           "VIRTUAL_KEYS", "assign",
           "base_controllers", "canonical", "check_target", "controller_table"]

STUDY_KEYS = ("name", "description", "base", "overrides", "grid", "monte_carlo")
GAMMA_SCALE = "optimal.gamma_scale"
"""Virtual key: a factor on the base γ (the arm's default γ when the base gives none)."""
GAIN_SCALE = "controller.gain_scale"
"""Virtual key: a factor on the run's controller's main gains, from its complete table on the
arm (:meth:`ocr.control.registry.ControllerType.scaled`): the knob of a tuning search."""
VIRTUAL_KEYS = (GAMMA_SCALE, GAIN_SCALE)
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")

DOTTED_KEYS: frozenset[str] = frozenset(
    [f"{table}.{key.name}" for table, keys in SCHEMA.items() for key in keys]
    + [f"{table}.{key.name}" for table, keys in shared_table_keys().items() for key in keys])
"""Every ``table.key`` of the experiment schema (free tables such as ``trajectory.*`` aside)."""


def canonical(value: Any) -> str:
    """JSON with sorted keys and every number as a float (1 and 1.0 hash the same)."""
    def norm(v):
        if isinstance(v, dict):
            return {str(k): norm(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [norm(x) for x in v]
        if isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
            return float(v)
        return v
    return json.dumps(norm(value), sort_keys=True, separators=(",", ":"))


def base_controllers(base: dict) -> tuple[dict, ...]:
    """The base experiment's controller tables, each with its ``type`` and ``name``."""
    tables = base.get("controllers") or [{"type": "pid+oc"}]
    return tuple(_named(dict(t)) for t in tables)


def _named(table: dict) -> dict:
    table.setdefault("type", "pid+oc")
    table.setdefault("name", table["type"])
    return table


def controller_table(value: Any, base: dict, where: str) -> dict:
    """A controller of a ``controller`` grid value: an inline table, a base controller's name,
    or a registered type.

    Raises:
        ConfigError: none of these (the closest is suggested).
    """
    if isinstance(value, dict):
        return _named(dict(value))
    by_name = {c["name"]: c for c in base_controllers(base)}
    if value in by_name:
        return dict(by_name[value])
    if value in CONTROLLERS:
        return {"name": value, "type": value}
    options = set(by_name) | set(CONTROLLERS)
    raise ConfigError(f"{where}: controller {value!r} is neither a [[controllers]] name of the "
                      f"base nor a type; {suggest(str(value), options)}")


def assign(data: dict, key: str, value: Any, base_dir: Path | None) -> None:
    """Set a dotted key of experiment data (a relative ``robot.path`` resolves in base_dir)."""
    parts = key.split(".")
    table = data
    for part in parts[:-1]:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise ConfigError(f"study key {key!r}: {part!r} is not a table of the experiment")
    if parts == ["robot", "path"] and base_dir is not None:
        value = str((base_dir / value).resolve())
    table[parts[-1]] = copy.deepcopy(value)


def check_target(key: str, where: str, virtual: tuple[str, ...] = ()) -> None:
    """Raise ConfigError unless ``key`` is a dotted key of the experiment (or ``virtual``)."""
    if key in virtual or key in DOTTED_KEYS or key in TABLES:  # a whole table is fine too
        return
    parts = key.split(".")
    head = parts[0]
    if head in FREE_TABLES and len(parts) > 1 and "" not in parts:
        return
    if head not in TABLES or "" in parts:
        options = set(TABLES) | set(virtual)
        raise ConfigError(f"{where}: {key!r} is not a dotted key into the experiment "
                          f"(table.key, e.g. 'robot.name'); {suggest(head, options)}")
    table = ".".join(parts[:-1])
    options = {k[len(table) + 1:] for k in DOTTED_KEYS | set(virtual)
               if k.startswith(f"{table}.") and "." not in k[len(table) + 1:]}
    raise ConfigError(f"{where}: {key!r} is not a key of the experiment's [{table}]; "
                      f"{suggest(parts[-1], options, 'its keys')}")
