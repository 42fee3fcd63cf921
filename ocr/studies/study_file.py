"""Reading study files: the base experiment, the grid, the Monte Carlo table, bundled studies.

The format is described in :mod:`ocr.studies.study`.
"""

from __future__ import annotations

import copy
from importlib.resources import files
from pathlib import Path
from typing import Any, cast

from ocr.exceptions import ConfigError
from ocr.experiments.config import loads_toml, parse_config, read_text
from ocr.experiments.schema import TABLES
from ocr.experiments.toml_writer import dumps_toml
from ocr.keys import suggest
from ocr.safe_paths import check_name
from ocr.studies.study import GridAxis, MonteCarlo, Study
from ocr.studies.study_keys import (
    DISTRIBUTIONS,
    STUDY_KEYS,
    VIRTUAL_KEYS,
    assign,
    canonical,
    check_target,
    controller_table,
)

__all__ = ["bundled_studies", "load_study", "parse_study", "resolve_study"]


def _load_base(value: Any, study_dir: Path | None, source: str) -> tuple[dict, Path | None]:
    if isinstance(value, dict):
        return copy.deepcopy(value), study_dir
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{source}: base must be a table, a bundled experiment name such as "
                          "'paper', or a path to an experiment file")
    if not value.endswith(".toml"):
        resource = files("ocr.experiments") / "configs" / f"{value}.toml"
        if not resource.is_file():
            raise ConfigError(f"{source}: no bundled experiment {value!r}; use 'paper' or a "
                              "path to an experiment .toml file")
        return loads_toml(resource.read_text(encoding="utf-8"), f"{value}.toml"), None
    path = (study_dir or Path.cwd()) / value
    try:
        text = read_text(path, "base experiment")
    except OSError:
        raise ConfigError(f"{source}: base experiment {str(path)!r} cannot be read; check the "
                          "path (relative to the study file)") from None
    return loads_toml(text, str(path)), path.parent


def _grid_axis(key: str, values: Any, base: dict, source: str) -> GridAxis:
    where = f"{source} [grid] {key!r}"
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{where}: give a non-empty list of values")
    if key == "controller":
        axis = GridAxis(key, "controller", tuple(controller_table(v, base, where) for v in values))
        names = [c["name"] for c in axis.values]
    elif "." not in key and key not in TABLES:
        if not all(isinstance(v, dict) for v in values):
            raise ConfigError(f"{where}: not a dotted key into the experiment nor a group of "
                              f"tables; {suggest(key, set(TABLES) | {'controller'})}")
        cases = []
        for i, case in enumerate(values):
            settings = dict(case)
            label = settings.pop("label", None)
            if not isinstance(label, str) or not label:
                raise ConfigError(f"{where}: case {i + 1} needs a label (a string)")
            for target in settings:
                check_target(target, f"{where} case {label!r}", VIRTUAL_KEYS)
            cases.append((label, settings))
        axis = GridAxis(key, "group", tuple(cases))
        names = [c[0] for c in cases]
    else:
        check_target(key, where, VIRTUAL_KEYS)
        axis = GridAxis(key, "target", tuple(values))
        names = [canonical(v) for v in values]
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise ConfigError(f"{where}: the value {dup[0]} appears twice; give each value once")
    return axis


def _monte_carlo(table: Any, source: str) -> MonteCarlo:
    where = f"{source} [monte_carlo]"
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table")
    samples, seed = table.get("samples"), table.get("seed", 0)
    for name, value, low in (("samples", samples, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"{where}: {name} must be an integer >= {low}, got {value!r}")
    dists = []
    for key, spec in table.items():
        if key in ("samples", "seed"):
            continue
        check_target(key, f"{where} {key!r}", VIRTUAL_KEYS)
        if spec != "sample-index":
            kind = next(iter(spec)) if isinstance(spec, dict) and len(spec) == 1 else None
            if kind not in DISTRIBUTIONS:
                raise ConfigError(f"{where} {key!r}: give \"sample-index\" or one of "
                                  + ", ".join(f"{{{d} = [...]}}" for d in DISTRIBUTIONS)
                                  + (f"; {suggest(str(kind), DISTRIBUTIONS)}" if kind else ""))
            args = spec[kind]
            if not isinstance(args, list) or not args or (kind != "choice" and len(args) != 2):
                raise ConfigError(f"{where} {key!r}: {kind} needs "
                                  + ("a non-empty list" if kind == "choice" else "[a, b]"))
            if kind == "loguniform" and not min(args) > 0:
                raise ConfigError(f"{where} {key!r}: loguniform bounds must be > 0")
        dists.append((key, spec))
    return MonteCarlo(cast(int, samples), cast(int, seed), tuple(dists))  # (checked above)


def parse_study(text: str, source: str = "<study>", base_dir: Path | None = None) -> Study:
    """Parse and validate a study file's text.

    Args:
        text: The TOML document.
        source: Its name, for messages.
        base_dir: Folder of the study file (relative base and robot paths resolve there).

    Raises:
        ConfigError: bad TOML, unknown keys (with the closest valid one), an invalid base or
            dimension; every run is checked by :meth:`Study.runs`.
    """
    data = loads_toml(text, source)
    for key in data:
        if key not in STUDY_KEYS:
            raise ConfigError(f"{source}: unknown study key {key!r}; {suggest(key, STUDY_KEYS)}")
    if "base" not in data:
        raise ConfigError(f"{source}: a study needs a base experiment: base = \"paper\", a "
                          "path, or a [base] table")
    base, folder = _load_base(data["base"], base_dir, source)
    for key in base:
        if key not in TABLES and key != "controllers":
            raise ConfigError(f"{source}: unknown key {key!r} in the base experiment; "
                              f"{suggest(key, (*TABLES, 'controllers'))}")
    robot = base.get("robot", {})
    if isinstance(robot, dict) and robot.get("path") and folder is not None:
        robot["path"] = str((folder / robot["path"]).resolve())
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: [overrides] must be a table of dotted keys")
    for key, value in overrides.items():
        if key in VIRTUAL_KEYS:
            raise ConfigError(f"{source} [overrides]: {key} is for [grid] and "
                              "[monte_carlo]; set the gains themselves here instead")
        check_target(key, f"{source} [overrides]")
        assign(base, key, value, base_dir)
    parse_config(dumps_toml(base), source=f"{source} (base)")
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"{source}: [grid] must be a table of lists")
    axes = tuple(_grid_axis(k, v, base, source) for k, v in grid.items())
    mc = _monte_carlo(data["monte_carlo"], source) if "monte_carlo" in data else None
    name = check_name(str(data.get("name", Path(source).stem)), f"{source}: name", ConfigError)
    return Study(name, str(data.get("description", "")), base, axes, mc, text, source,
                 base_dir)


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        ConfigError: missing, unreadable or invalid.
    """
    path = Path(path)
    try:
        text = read_text(path, "study file")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such study file; check the path or run "
                          "`ocr sweep --list` for the bundled ones") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None
    return parse_study(text, source=str(path), base_dir=path.parent.resolve())


def bundled_studies() -> dict[str, str]:
    """The bundled studies: name → description."""
    folder = files("ocr.studies").joinpath("configs")
    out = {}
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            text = item.read_text(encoding="utf-8")
            out[item.name[:-5]] = str(loads_toml(text, item.name).get("description", ""))
    return out


def resolve_study(ref: str | Path) -> Study:
    """A study from a file path, or a bundled study by name (e.g. ``"gamma-sweep"``).

    Raises:
        ConfigError: neither an existing file nor a bundled name (the closest is suggested).
    """
    path = Path(ref)
    if path.is_file() or path.suffix == ".toml":
        return load_study(path)
    names = bundled_studies()
    if str(ref) not in names:
        raise ConfigError(f"unknown study {str(ref)!r}: not a file nor a bundled study; "
                          f"{suggest(str(ref), names)} (see `ocr sweep --list`)")
    text = (files("ocr.studies") / "configs" / f"{ref}.toml").read_text(encoding="utf-8")
    return parse_study(text, source=f"{ref}.toml")
