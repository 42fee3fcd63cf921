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
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ocr.control.registry import CONTROLLERS
from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig, parse_config
from ocr.experiments.toml_writer import dumps_toml
from ocr.studies.scaling import scaled_gains, scaled_gamma
from ocr.studies.study_keys import (
    GAIN_SCALE,
    GAMMA_SCALE,
    VIRTUAL_KEYS,
    assign,
    base_controllers,
    canonical,
)

__all__ = ["MAX_RUNS", "GridAxis", "MonteCarlo", "RunSpec", "Study"]

MAX_RUNS = 10_000
"""Most runs of a study (``ocr sweep --max-runs`` raises it); checked before any is built."""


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
        controller_type: Its type (a registered type, :data:`ocr.control.registry.CONTROLLERS`).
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

    def _axes(self) -> list[GridAxis]:
        axes = list(self.grid)
        if not any(a.kind == "controller" for a in axes):
            axes.append(GridAxis("controller", "controller", base_controllers(self.base)))
        return axes

    @property
    def run_count(self) -> int:
        """The number of runs, from the sizes of the grid and the samples (nothing expanded)."""
        count = self.monte_carlo.samples if self.monte_carlo else 1
        for axis in self._axes():
            count *= len(axis.values)
        return count

    def check_size(self, max_runs: int = MAX_RUNS) -> int:
        """The number of runs, checked against ``max_runs`` before any run is built.

        Raises:
            ConfigError: more runs than ``max_runs``.
        """
        count = self.run_count
        if count > max_runs:
            raise ConfigError(f"{self.source}: the study has {count:.3g} runs, more than the "
                              f"{max_runs} allowed; shrink its [grid] or samples, or raise the "
                              "cap with --max-runs")
        return count

    def runs(self, duration: float | None = None, limit: int | None = None,
             max_runs: int = MAX_RUNS) -> list[RunSpec]:
        """Expand the study into runs (grid product, then samples), validating each.

        Args:
            duration: Override of the simulated time of every run [s].
            limit: Build only the first ``limit`` runs (the others are never expanded).
            max_runs: Refuse a study of more runs (checked from the sizes, before expanding).

        Raises:
            ConfigError: too many runs, a run is not a valid experiment, or two runs are the
                same.
        """
        self.check_size(max_runs)
        axes = self._axes()
        mc = self.monte_carlo
        draws: dict[int, dict[str, Any]] = {}

        def sample(i: int) -> dict[str, Any] | None:
            if mc is None:
                return None
            if i not in draws:
                draws[i] = mc.draw(i)
            return draws[i]

        out: list[RunSpec] = []
        seen: dict[str, int] = {}
        sizes = [len(a.values) for a in axes] + [mc.samples if mc else 1]
        total = self.run_count if limit is None else min(self.run_count, max(int(limit), 0))
        for index in range(total):
            combo = _unrank(index, sizes, axes)
            run = self._run(index, axes, combo[:-1], sample(combo[-1]), combo[-1], duration)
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
        scale = gain_scale = None
        for key, value in sets:
            scale = value if key == GAMMA_SCALE else scale
            gain_scale = value if key == GAIN_SCALE else gain_scale
            if key not in VIRTUAL_KEYS:
                assign(data, key, value, self.base_dir)
        if duration is not None:
            data.setdefault("experiment", {})["duration"] = float(duration)
        data["controllers"] = [ctrl]
        source = f"{self.source} run {index}"
        if scale is not None and "gamma" in CONTROLLERS[ctrl.get("type", "pid+oc")].key_names:
            ctrl["gamma"] = scaled_gamma(data, ctrl, float(scale), source)
        if gain_scale is not None:
            ctrl = scaled_gains(data, ctrl, float(gain_scale), source)
            data["controllers"] = [ctrl]
        text = dumps_toml(data)
        config = parse_config(text, source=source)
        hashed = {k: v for k, v in data.items() if k != "output"}
        hashed["experiment"] = {k: v for k, v in data.get("experiment", {}).items()
                                if k not in ("name", "description")}
        run_id = hashlib.sha256(canonical({"params": params, "experiment": hashed}).encode()
                                ).hexdigest()[:12]
        data.setdefault("experiment", {})["name"] = f"{self.name}-{run_id}"
        spec = config.controllers[0]
        return RunSpec(run_id, index, params, config.robot_ref, str(spec["name"]),
                       str(spec["type"]), dumps_toml(data), source)


def _unrank(index: int, sizes: list[int], axes: list[GridAxis]) -> tuple:
    """The grid values and sample index of run ``index`` (the last dimension varying fastest,
    as ``itertools.product``), without building the product."""
    picks = []
    for size in reversed(sizes):
        index, k = divmod(index, size)
        picks.append(k)
    picks.reverse()
    return (*(axis.values[k] for axis, k in zip(axes, picks[:-1], strict=True)), picks[-1])
