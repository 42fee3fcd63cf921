"""Study files (TOML): a base experiment and a parameter space, expanded into runs.

A study names a base experiment (an inline ``[base]`` table with the experiment schema of
:mod:`ocr.experiments.config`, ``base = "paper"`` for a bundled experiment, or a path relative
to the study file), optional ``[overrides]`` applied to it, and the space to explore:

- ``[grid]``: dotted keys into the experiment (``"robot.name" = ["paper-arm", ...]``), the
  virtual keys ``controller`` (ONE controller per run, by name from the base's
  ``[[controllers]]``, by type, or as an inline table) and ``optimal.gamma_scale`` (a factor on
  the base γ), and groups (``[[grid.NAME]]`` tables with a ``label`` and dotted keys set
  together); expanded as a Cartesian product, the last key varying fastest;
- ``[monte_carlo]``: ``samples``, ``seed`` and distributions per dotted key (``"sample-index"``,
  ``{uniform = [a, b]}``, ``{loguniform = [a, b]}``, ``{normal = [mean, std]}``,
  ``{integers = [a, b]}`` (inclusive), ``{choice = [...]}``); every grid point gets the same
  samples (common random numbers). Sample i draws from ``default_rng([seed, i])``, so it does
  not depend on the number of samples.

Without a ``controller`` key every base controller is run. A run's id is a hash of its
parameters and of its full experiment, so editing the base gives new ids.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import re
from dataclasses import dataclass
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig, parse_config, tomllib
from ocr.experiments.factory import CONTROLLER_TYPES

__all__ = ["DISTRIBUTIONS", "EXPERIMENT_TABLES", "GridAxis", "MonteCarlo", "RunSpec", "Study",
           "bundled_studies", "dumps_toml", "load_study", "parse_study", "resolve_study"]

STUDY_KEYS = ("name", "description", "base", "overrides", "grid", "monte_carlo")
EXPERIMENT_TABLES = ("experiment", "robot", "control", "pid", "optimal", "trajectory", "plant",
                     "output")
GAMMA_SCALE = "optimal.gamma_scale"
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, sorted(options), n=1, cutoff=0.5)
    return f"did you mean {close[0]!r}?" if close else f"valid: {', '.join(sorted(options))}"


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (int, float)):
        return repr(value) if not isinstance(value, float) else repr(float(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


def dumps_toml(data: dict) -> str:
    """TOML text of nested tables (``tomllib.loads`` gives ``data`` back); arrays of tables
    (lists of dicts) become ``[[...]]`` sections, deeper tables inside them inline tables."""
    lines: list[str] = []

    def is_aot(v: Any) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    def emit(path: list[str], table: dict, header: str | None) -> None:
        plain = [(k, v) for k, v in table.items() if not isinstance(v, dict) and not is_aot(v)]
        if header is not None:
            lines.append(header)
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in plain)
        for k, v in table.items():
            sub = [*path, _toml_key(k)]
            if isinstance(v, dict):
                emit(sub, v, "[" + ".".join(sub) + "]")
            elif is_aot(v):
                for item in v:
                    lines.append("[[" + ".".join(sub) + "]]")
                    lines.extend(f"{_toml_key(a)} = {_toml_value(b)}" for a, b in item.items())

    emit([], data, None)
    return "\n".join(lines) + "\n"


def _canonical(value: Any) -> str:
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


class GridAxis(NamedTuple):
    """One dimension of the grid.

    Attributes:
        key: Dotted key, ``controller``, or a group name (the CSV column).
        kind: ``"target"`` (a dotted key), ``"controller"`` or ``"group"``.
        values: The values; for a controller, controller tables; for a group, (label, settings).
    """

    key: str
    kind: str
    values: tuple


@dataclass(frozen=True)
class MonteCarlo:
    """Random samples: ``samples`` draws of the ``distributions`` (key → spec) from ``seed``."""

    samples: int
    seed: int
    distributions: tuple[tuple[str, Any], ...]

    def draw(self, index: int) -> dict[str, Any]:
        """The values of sample ``index``, by dotted key."""
        rng = np.random.default_rng([self.seed, index])
        out: dict[str, Any] = {}
        for key, spec in self.distributions:
            if spec == "sample-index":
                out[key] = index
                continue
            (kind, args), = spec.items()
            if kind == "uniform":
                out[key] = float(rng.uniform(*args))
            elif kind == "loguniform":
                out[key] = float(np.exp(rng.uniform(np.log(args[0]), np.log(args[1]))))
            elif kind == "normal":
                out[key] = float(rng.normal(*args))
            elif kind == "integers":
                out[key] = int(rng.integers(args[0], args[1], endpoint=True))
            else:
                out[key] = copy.deepcopy(args[int(rng.integers(len(args)))])
        return out


@dataclass(frozen=True)
class RunSpec:
    """One run: one experiment with one controller.

    Attributes:
        run_id: 12 hex digits, a hash of ``params`` and of the experiment.
        index: Position in the study's expansion.
        params: Varied parameters, by CSV column (a group gives its label).
        robot: Robot name or URDF path.
        controller: Controller name.
        controller_type: Its type (one of ``CONTROLLER_TYPES``).
        config_text: The run's complete experiment TOML, named ``<study>-<run_id>``
            (``ocr run`` accepts it).
        source: Name for messages.
    """

    run_id: str
    index: int
    params: dict[str, Any]
    robot: str
    controller: str
    controller_type: str
    config_text: str
    source: str

    def config(self) -> ExperimentConfig:
        """The validated experiment of this run."""
        return parse_config(self.config_text, source=self.source)


@dataclass(frozen=True)
class Study:
    """A validated study (see the module docstring).

    Attributes:
        name: Study name (default the file's stem).
        description: One line.
        base: Experiment data (TOML tables) with the overrides applied.
        grid: Grid dimensions, in file order.
        monte_carlo: Random samples, or None.
        text: The study file's text.
        source: Where it came from.
        base_dir: Folder against which relative ``robot.path`` values resolve.
    """

    name: str
    description: str
    base: dict
    grid: tuple[GridAxis, ...]
    monte_carlo: MonteCarlo | None
    text: str
    source: str
    base_dir: Path | None = None

    @property
    def param_columns(self) -> list[str]:
        """CSV columns of the varied parameters (``controller`` is always a column of its own)."""
        cols = [a.key for a in self.grid if a.kind != "controller"]
        if self.monte_carlo is not None:
            cols += ["sample"] + [k for k, _ in self.monte_carlo.distributions if k not in cols]
        return cols

    def runs(self, duration: float | None = None) -> list[RunSpec]:
        """Expand the study into runs (grid product, then samples), validating each.

        Args:
            duration: Override of the simulated time of every run [s].

        Raises:
            ConfigError: a run is not a valid experiment, or two runs are the same.
        """
        axes = list(self.grid)
        if not any(a.kind == "controller" for a in axes):
            axes.append(GridAxis("controller", "controller", _base_controllers(self.base)))
        mc = self.monte_carlo
        samples = [mc.draw(i) for i in range(mc.samples)] if mc else [None]
        out: list[RunSpec] = []
        seen: dict[str, int] = {}
        combos = itertools.product(*(a.values for a in axes), range(len(samples)))
        for index, combo in enumerate(combos):
            run = self._run(index, axes, combo[:-1], samples[combo[-1]], combo[-1], duration)
            if run.run_id in seen:
                raise ConfigError(f"{self.source}: runs {seen[run.run_id]} and {index} are the "
                                  "same; remove the duplicate value from [grid]")
            seen[run.run_id] = index
            out.append(run)
        return out

    def _run(self, index, axes, values, sample, sample_index, duration) -> RunSpec:
        data = copy.deepcopy(self.base)
        params: dict[str, Any] = {}
        sets: list[tuple[str, Any]] = []
        ctrl: dict = {}
        for axis, value in zip(axes, values, strict=True):
            if axis.kind == "controller":
                ctrl = dict(value)
                params["controller"] = ctrl["name"]
            elif axis.kind == "group":
                params[axis.key] = value[0]
                sets += list(value[1].items())
            else:
                params[axis.key] = value
                sets.append((axis.key, value))
        if sample is not None:
            params["sample"] = sample_index
            params.update(sample)
            sets += list(sample.items())
        scale = None
        for key, value in sets:
            scale = value if key == GAMMA_SCALE else scale
            if key != GAMMA_SCALE:
                _assign(data, key, value, self.base_dir)
        if duration is not None:
            data.setdefault("experiment", {})["duration"] = float(duration)
        data["controllers"] = [ctrl]
        source = f"{self.source} run {index}"
        if scale is not None and ctrl.get("type", "pid+oc") == "pid+oc":
            ctrl["gamma"] = _scaled_gamma(data, ctrl, float(scale), source)
        text = dumps_toml(data)
        config = parse_config(text, source=source)
        hashed = {k: v for k, v in data.items() if k != "output"}
        hashed["experiment"] = {k: v for k, v in data.get("experiment", {}).items()
                                if k not in ("name", "description")}
        run_id = hashlib.sha256(_canonical({"params": params, "experiment": hashed}).encode()
                                ).hexdigest()[:12]
        data.setdefault("experiment", {})["name"] = f"{self.name}-{run_id}"
        spec = config.controllers[0]
        return RunSpec(run_id, index, params, config.robot_ref, str(spec["name"]),
                       str(spec["type"]), dumps_toml(data), source)


def _base_controllers(base: dict) -> tuple[dict, ...]:
    tables = base.get("controllers") or [{"type": "pid+oc"}]
    return tuple(_named(dict(t)) for t in tables)


def _named(table: dict) -> dict:
    table.setdefault("type", "pid+oc")
    table.setdefault("name", table["type"])
    return table


def _controller(value: Any, base: dict, where: str) -> dict:
    if isinstance(value, dict):
        return _named(dict(value))
    by_name = {c["name"]: c for c in _base_controllers(base)}
    if value in by_name:
        return dict(by_name[value])
    if value in CONTROLLER_TYPES:
        return {"name": value, "type": value}
    options = set(by_name) | set(CONTROLLER_TYPES)
    raise ConfigError(f"{where}: controller {value!r} is neither a [[controllers]] name of the "
                      f"base nor a type; {_suggest(str(value), options)}")


def _assign(data: dict, key: str, value: Any, base_dir: Path | None) -> None:
    parts = key.split(".")
    table = data
    for part in parts[:-1]:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise ConfigError(f"study key {key!r}: {part!r} is not a table of the experiment")
    if parts == ["robot", "path"] and base_dir is not None:
        value = str((base_dir / value).resolve())
    table[parts[-1]] = copy.deepcopy(value)


def _check_target(key: str, where: str, virtual: tuple[str, ...] = ()) -> None:
    if key in virtual:
        return
    head = key.split(".")[0]
    if head not in EXPERIMENT_TABLES or "" in key.split("."):
        options = set(EXPERIMENT_TABLES) | set(virtual)
        raise ConfigError(f"{where}: {key!r} is not a dotted key into the experiment "
                          f"(table.key, e.g. 'robot.name'); {_suggest(head, options)}")


@cache
def _default_gamma(robot_table: str) -> tuple[float, ...]:
    from ocr.control.defaults import default_optimal_gains
    from ocr.experiments.runner import build_robot

    config = parse_config(dumps_toml({"robot": json.loads(robot_table)}), source="[robot]")
    return tuple(default_optimal_gains(build_robot(config)).gamma.tolist())


def _scaled_gamma(data: dict, ctrl: dict, scale: float, source: str):
    gamma = ctrl.get("gamma", data.get("optimal", {}).get("gamma"))
    if gamma is None:
        robot = parse_config(dumps_toml(data), source=source).robot
        gamma = list(_default_gamma(json.dumps(robot, sort_keys=True)))
    scaled = np.asarray(gamma, dtype=float) * scale
    return scaled.tolist() if scaled.ndim else float(scaled)


def _load_base(value: Any, study_dir: Path | None, source: str) -> tuple[dict, Path | None]:
    if isinstance(value, dict):
        return copy.deepcopy(value), study_dir
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{source}: base must be a table, a bundled experiment name such as "
                          "'paper', or a path to an experiment file")
    if not value.endswith(".toml"):
        resource = files("ocr.experiments").joinpath("configs", f"{value}.toml")
        if not resource.is_file():
            raise ConfigError(f"{source}: no bundled experiment {value!r}; use 'paper' or a "
                              "path to an experiment .toml file")
        return tomllib.loads(resource.read_text(encoding="utf-8")), None
    path = (study_dir or Path.cwd()) / value
    try:
        return tomllib.loads(path.read_text(encoding="utf-8")), path.parent
    except OSError:
        raise ConfigError(f"{source}: base experiment {str(path)!r} cannot be read; check the "
                          "path (relative to the study file)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc}); fix the syntax") from None


def _grid_axis(key: str, values: Any, base: dict, source: str) -> GridAxis:
    where = f"{source} [grid] {key!r}"
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{where}: give a non-empty list of values")
    if key == "controller":
        axis = GridAxis(key, "controller", tuple(_controller(v, base, where) for v in values))
        names = [c["name"] for c in axis.values]
    elif "." not in key and key not in EXPERIMENT_TABLES:
        if not all(isinstance(v, dict) for v in values):
            raise ConfigError(f"{where}: not a dotted key into the experiment nor a group of "
                              f"tables; {_suggest(key, set(EXPERIMENT_TABLES) | {'controller'})}")
        cases = []
        for i, case in enumerate(values):
            settings = dict(case)
            label = settings.pop("label", None)
            if not isinstance(label, str) or not label:
                raise ConfigError(f"{where}: case {i + 1} needs a label (a string)")
            for target in settings:
                _check_target(target, f"{where} case {label!r}", (GAMMA_SCALE,))
            cases.append((label, settings))
        axis = GridAxis(key, "group", tuple(cases))
        names = [c[0] for c in cases]
    else:
        _check_target(key, where, (GAMMA_SCALE,))
        axis = GridAxis(key, "target", tuple(values))
        names = [_canonical(v) for v in values]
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
        _check_target(key, f"{where} {key!r}", (GAMMA_SCALE,))
        if spec != "sample-index":
            kind = next(iter(spec)) if isinstance(spec, dict) and len(spec) == 1 else None
            if kind not in DISTRIBUTIONS:
                raise ConfigError(f"{where} {key!r}: give \"sample-index\" or one of "
                                  + ", ".join(f"{{{d} = [...]}}" for d in DISTRIBUTIONS)
                                  + (f"; {_suggest(str(kind), DISTRIBUTIONS)}" if kind else ""))
            args = spec[kind]
            if not isinstance(args, list) or not args or (kind != "choice" and len(args) != 2):
                raise ConfigError(f"{where} {key!r}: {kind} needs "
                                  + ("a non-empty list" if kind == "choice" else "[a, b]"))
            if kind == "loguniform" and not min(args) > 0:
                raise ConfigError(f"{where} {key!r}: loguniform bounds must be > 0")
        dists.append((key, spec))
    return MonteCarlo(samples, seed, tuple(dists))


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
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc}); fix the syntax") from None
    for key in data:
        if key not in STUDY_KEYS:
            raise ConfigError(f"{source}: unknown study key {key!r}; {_suggest(key, STUDY_KEYS)}")
    if "base" not in data:
        raise ConfigError(f"{source}: a study needs a base experiment: base = \"paper\", a "
                          "path, or a [base] table")
    base, folder = _load_base(data["base"], base_dir, source)
    for key in base:
        if key not in EXPERIMENT_TABLES and key != "controllers":
            raise ConfigError(f"{source}: unknown key {key!r} in the base experiment; "
                              f"{_suggest(key, EXPERIMENT_TABLES + ('controllers',))}")
    robot = base.get("robot", {})
    if isinstance(robot, dict) and robot.get("path") and folder is not None:
        robot["path"] = str((folder / robot["path"]).resolve())
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: [overrides] must be a table of dotted keys")
    for key, value in overrides.items():
        if key == GAMMA_SCALE:
            raise ConfigError(f"{source} [overrides]: {GAMMA_SCALE} is for [grid] and "
                              "[monte_carlo]; set optimal.gamma here instead")
        _check_target(key, f"{source} [overrides]")
        _assign(base, key, value, base_dir)
    parse_config(dumps_toml(base), source=f"{source} (base)")
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"{source}: [grid] must be a table of lists")
    axes = tuple(_grid_axis(k, v, base, source) for k, v in grid.items())
    mc = _monte_carlo(data["monte_carlo"], source) if "monte_carlo" in data else None
    name = data.get("name", Path(source).stem)
    return Study(str(name), str(data.get("description", "")), base, axes, mc, text, source,
                 base_dir)


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        ConfigError: missing, unreadable or invalid.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such study file; check the path or run "
                          "`ocr sweep --list` for the bundled ones") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None
    return parse_study(text, source=str(path), base_dir=path.parent.resolve())


def bundled_studies() -> dict[str, str]:
    """The bundled studies: name → description."""
    folder = files("ocr.studies").joinpath("configs")
    out = {}
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            text = item.read_text(encoding="utf-8")
            out[item.name[:-5]] = str(tomllib.loads(text).get("description", ""))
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
                          f"{_suggest(str(ref), names)} (see `ocr sweep --list`)")
    text = files("ocr.studies").joinpath("configs", f"{ref}.toml").read_text(encoding="utf-8")
    return parse_study(text, source=f"{ref}.toml")
