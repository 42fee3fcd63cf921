"""Run an experiment: build everything its configuration names, simulate each controller on the
same plant and trajectory, summarise, and save."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig
from ocr.experiments.factory import make_controller, make_encoder, make_plant
from ocr.experiments.summary import summarize
from ocr.kinematics import TaskKinematics
from ocr.robots import RobotModel, load_robot
from ocr.sim.reach import ensure_reachable
from ocr.sim.simulate import SimResult, simulate
from ocr.sim.trajectory_spec import make_trajectory

__all__ = ["ExperimentRun", "build_robot", "initial_configuration", "run_experiment",
           "save_experiment"]


@dataclass(frozen=True)
class ExperimentRun:
    """The outcome of :func:`run_experiment`.

    Attributes:
        config: The configuration that was run.
        robot: The arm and task.
        q0: Initial configuration, of shape (nq,).
        results: Time series per controller name.
        summaries: :func:`~ocr.experiments.summary.summarize` per controller name.
    """

    config: ExperimentConfig
    robot: RobotModel
    q0: np.ndarray
    results: dict[str, SimResult]
    summaries: dict[str, dict]

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C stopped the run."""
        return any(r.status == "interrupted" for r in self.results.values())


def build_robot(config: ExperimentConfig) -> RobotModel:
    """The ``[robot]`` table as a :class:`RobotModel`."""
    table = config.robot
    lock = table.get("lock")
    return load_robot(config.robot_ref, frame=table.get("frame"), axes=table.get("axes"),
                      lock=dict(lock) if isinstance(lock, dict) else lock,
                      gravity=table.get("gravity"))


def initial_configuration(robot: RobotModel, table: dict) -> np.ndarray:
    """q(0) from ``q0`` [rad] or ``q0_deg`` [deg] (one value per joint), else home."""
    if "q0" in table and "q0_deg" in table:
        raise ConfigError("[robot] gives both q0 and q0_deg; keep one")
    values = table.get("q0", table.get("q0_deg"))
    if values is None:
        return robot.q_home.copy()
    angles = np.asarray(values, dtype=float).reshape(-1)
    if angles.shape != (robot.nv,) or not np.all(np.isfinite(angles)):
        raise ConfigError(f"[robot] q0 needs {robot.nv} finite joint values, got {values!r}")
    if "q0_deg" in table:
        angles = np.radians(angles)
    return pin.integrate(robot.model, pin.neutral(robot.model), angles)


def run_experiment(config: ExperimentConfig, *, duration: float | None = None,
                   progress: bool = False, strict: bool | None = None,
                   on_divergence: str = "stop") -> ExperimentRun:
    """Simulate every controller of the configuration.

    Args:
        config: Validated configuration.
        duration: Override of the simulated time [s] (e.g. a short check).
        progress: Show a progress bar per controller (tqdm).
        strict: Refuse an unreachable trajectory instead of warning (default: the
            configuration's ``plant.strict``, else False).
        on_divergence: ``"stop"``: a controller whose loop diverges keeps its samples so far
            with status ``"diverged"`` and the others still run; ``"raise"``: raise
            :class:`~ocr.exceptions.DivergenceError`.

    Ctrl-C stops the current controller's run; what was computed is kept and the remaining
    controllers are skipped.
    """
    robot = build_robot(config)
    q0 = initial_configuration(robot, config.robot)
    kin = TaskKinematics(robot)
    trajectory = make_trajectory(config.trajectory, robot.m, kin.position(q0))
    duration = config.duration if duration is None else float(duration)
    if not (duration > 0 and np.isfinite(duration)):
        raise ConfigError(f"duration must be a positive number of seconds, got {duration!r}")
    ensure_reachable(robot, trajectory, duration,
                     strict=bool(config.plant.get("strict", False) if strict is None else strict))
    control = config.control
    sample_time = float(control.get("sample_time", 1e-3))
    encoder = make_encoder(config.plant)
    results: dict[str, SimResult] = {}
    for spec in config.controllers:
        plant = make_plant(robot, config.plant)
        ctrl = make_controller(robot, spec, sample_time=sample_time,
                               torque_limit=control.get("torque_limit"))
        plant_kin = TaskKinematics(robot, plant.model)
        bar = _progress_bar(ctrl.name, duration, sample_time) if progress else None
        try:
            res = simulate(plant, ctrl, trajectory, duration, q0, task_position=plant_kin.position,
                           encoder=encoder, seed=int(config.plant.get("seed", 0)),
                           on_divergence=on_divergence,
                           progress=None if bar is None else bar.update_to)
        finally:
            if bar is not None:
                bar.close()
        res.meta.update(_meta(config, robot, q0, spec, sample_time))
        results[ctrl.name] = res
        if res.status == "interrupted":
            break
    summaries = {name: summarize(res, robot.axes) for name, res in results.items()}
    return ExperimentRun(config, robot, q0, results, summaries)


def _meta(config: ExperimentConfig, robot: RobotModel, q0, spec, sample_time) -> dict:
    return {
        "experiment": config.name, "robot": config.robot_ref, "frame": robot.frame,
        "axes": robot.axes, "lock": _applied_locks(config),
        "locked": list(robot.locked), "q0": np.asarray(q0).tolist(),
        "controller": {k: (np.asarray(v).tolist() if isinstance(v, (list, tuple, np.ndarray))
                           else v) for k, v in spec.items()},
        "sample_time": sample_time, "torque_limit": config.control.get("torque_limit"),
    }


def _applied_locks(config: ExperimentConfig) -> dict[str, float]:
    """The locks the robot was loaded with: the configuration's, else the built-in's."""
    lock = config.robot.get("lock")
    if lock is not None:
        return {str(k): float(v) for k, v in dict(lock).items()} if isinstance(lock, dict) \
            else dict.fromkeys(map(str, lock), 0.0)
    if config.robot.get("path"):
        return {}
    from ocr.robots.registry import ROBOTS

    spec = ROBOTS.get(str(config.robot.get("name")))
    return dict(spec.lock) if spec else {}


def _progress_bar(name: str, duration: float, sample_time: float):
    from tqdm import tqdm

    class _Bar(tqdm):
        def update_to(self, k: int, total: int) -> None:
            self.total = total
            self.update(k - self.n)

    steps = int(round(duration / sample_time)) + 1
    return _Bar(desc=f"{name:>8s}", total=steps, unit=" samples", leave=False,
                dynamic_ncols=True)


def save_experiment(run: ExperimentRun, out_dir: str | Path, *, overwrite: bool = False,
                    plots: bool = True) -> Path:
    """Write the results folder (time series, summary, config, figures) atomically."""
    from ocr.experiments.results import write_results

    extra: dict[str, bytes] = {}
    if plots:
        extra = _figures(run)
    return write_results(out_dir, run.results, axes=run.robot.axes,
                         joint_names=run.robot.joint_names, config_text=run.config.text,
                         extra_files=extra, overwrite=overwrite)


def _figures(run: ExperimentRun) -> dict[str, bytes]:
    import tempfile

    from ocr.experiments.plots import plot_all

    bound = run.config.control.get("torque_limit")
    with tempfile.TemporaryDirectory() as tmp:
        paths = plot_all(run.results, run.robot.axes, run.robot.joint_names, Path(tmp),
                         bound=bound)
        return {f"figures/{p.name}": p.read_bytes() for p in paths}
