"""Run an experiment: build everything its configuration names, simulate each controller on the
same plant and trajectory, summarise, and save."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pinocchio as pin

from ocr._version import __version__
from ocr.control.loop_modes import warn_sampled_loop
from ocr.control.registry import BuildContext, controller_type
from ocr.exceptions import AxesError, ConfigError, GainError, TrajectoryError
from ocr.experiments.config import ExperimentConfig
from ocr.experiments.factory import make_encoder, make_plant, run_backend
from ocr.experiments.schema import SCHEMA, default
from ocr.experiments.summary import RunSummary, summarize
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks import Task
from ocr.robots import RobotModel, RobotRef
from ocr.robots.joints import JointInfo
from ocr.safe_paths import short_repr
from ocr.sim.budget import check_budget, check_duration
from ocr.sim.feasibility import ensure_feasible
from ocr.sim.posture import warn_singular_start
from ocr.sim.reach import ensure_reachable
from ocr.sim.simulate import SimResult, simulate
from ocr.sim.task_paths import OrientationTrajectory, PoseTrajectory, make_task_trajectory
from ocr.sim.task_setup import task_axes_text, task_of, task_record
from ocr.sim.trajectory_spec import make_trajectory

__all__ = ["ExperimentRun", "build_robot", "build_task", "initial_configuration", "labels_of",
           "run_experiment", "save_experiment"]


@dataclass(frozen=True)
class ExperimentRun:
    """The outcome of :func:`run_experiment`.

    Attributes:
        config: The configuration that was run.
        robot: The arm and task.
        q0: Initial configuration, of shape (nq,).
        results: Time series per controller name.
        summaries: :class:`~ocr.experiments.summary.RunSummary` per controller name.
        effective: The TOML of what ran, every default filled in (:func:`effective_config`).
        task: The task the controllers tracked (None: the robot's position task).
    """

    config: ExperimentConfig
    robot: RobotModel
    q0: np.ndarray
    results: dict[str, SimResult]
    summaries: dict[str, RunSummary]
    effective: str = ""
    task: Task | None = None

    @property
    def labels(self) -> str | tuple[str, ...]:
        """The task's axis labels: the robot's axes letters for a position task (``"xz"``), a
        tuple such as ``("x", "y", "z", "rx", "ry", "rz")`` for the others."""
        return labels_of(self.robot, self.task)

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C stopped the run."""
        return any(r.status == "interrupted" for r in self.results.values())


def build_robot(config: ExperimentConfig) -> RobotModel:
    """The ``[robot]`` table as a :class:`RobotModel`."""
    return RobotRef.from_table(config.robot).load()


def build_task(config: ExperimentConfig, robot: RobotModel, model: pin.Model | None = None
               ) -> Task:
    """The task of the ``[robot]`` table (``task``, ``axes``) on the loaded robot, or on
    another model of it (the plant's).

    Raises:
        AxesError: an unknown task or bad axes, naming the file.
    """
    try:
        return task_of(RobotRef.from_table(config.robot), robot, model)
    except AxesError as exc:
        raise AxesError(f"{config.source}: [robot] {exc}") from None


def labels_of(robot: RobotModel, task: Task | None) -> str | tuple[str, ...]:
    """Axis labels of a run: ``robot.axes`` for a position task, else ``task.labels``."""
    return robot.axes if task is None or task.kind == "position" else tuple(task.labels)


def initial_configuration(robot: RobotModel, table: dict) -> np.ndarray:
    """q(0) from ``q0`` [rad] or ``q0_deg`` [deg] (one value per joint), else home."""
    if "q0" in table and "q0_deg" in table:
        raise ConfigError("[robot] gives both q0 and q0_deg; keep one")
    values = table.get("q0", table.get("q0_deg"))
    if values is None:
        return robot.q_home.copy()
    angles = np.asarray(values, dtype=float).reshape(-1)
    if angles.shape != (robot.nv,) or not np.all(np.isfinite(angles)):
        raise ConfigError(f"[robot] q0 needs {robot.nv} finite joint values, got "
                          f"{short_repr(values)}")
    if "q0_deg" in table:
        angles = np.radians(angles)
    return pin.integrate(robot.model, pin.neutral(robot.model), angles)


def run_experiment(config: ExperimentConfig, *, duration: float | None = None,
                   progress: bool = False, strict: bool | None = None,
                   on_divergence: str = "stop", max_samples: int | None = None,
                   backend: str | None = None) -> ExperimentRun:
    """Simulate every controller of the configuration.

    Args:
        config: Validated configuration.
        duration: Override of the simulated time [s] (e.g. a short check).
        progress: Show a progress bar per controller (tqdm).
        strict: Refuse a trajectory that leaves the workspace or cannot be followed inside
            the joint limits (:func:`~ocr.sim.feasibility.ensure_feasible`) instead of
            warning (default: the configuration's ``plant.strict``, else False). A singular
            start posture only warns (:func:`~ocr.sim.posture.warn_singular_start`).
        on_divergence: ``"stop"``: a controller whose loop diverges keeps its samples so far
            with status ``"diverged"`` and the others still run; ``"raise"``: raise
            :class:`~ocr.exceptions.DivergenceError`.
        max_samples: Cap on each run's samples (default the configuration's
            ``experiment.max_samples``, else :data:`ocr.sim.budget.MAX_SAMPLES`).
        backend: ``"auto"``, ``"python"`` or ``"compiled"`` for the controllers, the plant and
            the loop (:mod:`ocr.backend`); default the configuration's ``control.backend``.
            ``OCR_BACKEND`` in the environment overrides both.

    Ctrl-C stops the current controller's run; what was computed is kept and the remaining
    controllers are skipped.
    """
    robot = build_robot(config)
    task = build_task(config, robot)
    tracked = task.kind != "position"
    q0 = initial_configuration(robot, config.robot)
    kin = TaskKinematics(robot)
    with _where(config, "trajectory"):
        if tracked:
            task.measure(q0)
            trajectory = make_task_trajectory(config.trajectory, task,
                                              task.data.oMf[task.frame_id].copy())
        else:
            trajectory = make_trajectory(config.trajectory, robot.m, kin.position(q0))
    duration = config.duration if duration is None else check_duration(duration)
    plant_table = config.plant
    control = config.control
    sample_time = float(control.get("sample_time", default("control.sample_time")))
    if max_samples is None:
        max_samples = config.max_samples
    check_budget(duration, sample_time, nq=robot.nq, nv=robot.nv, m=task.m,
                 substeps=int(plant_table.get("substeps", default("plant.substeps"))),
                 max_samples=max_samples)  # before any work: refuse absurd runs in one line
    strict = bool(plant_table.get("strict", default("plant.strict")) if strict is None
                  else strict)
    position_part = (trajectory.position
                     if isinstance(trajectory, (PoseTrajectory, OrientationTrajectory))
                     else trajectory)  # (a pose or orientation path exactly when tracked)
    if position_part is not None:  # an orientation task has no position to check for reach
        ensure_reachable(robot, position_part, duration, strict=strict)
    ensure_feasible(robot, trajectory, duration, q0, strict=strict,  # inside the joint limits
                    task=task if tracked else None)
    warn_singular_start(robot, q0)
    given = task if tracked else None  # None: the robot's position task, as before
    backend = run_backend(config.control, config.source, backend)
    context = BuildContext(sample_time, control.get("torque_limit"), q0=q0, task=given,
                           backend=backend)
    with _where(config, "plant"):
        encoder = make_encoder(plant_table)
        make_plant(robot, plant_table, backend)  # checked once before any run
    seed = int(plant_table.get("seed", default("plant.seed")))
    results: dict[str, SimResult] = {}
    controllers: list[dict] = []
    for spec in config.controllers:
        plant = make_plant(robot, plant_table, backend)
        ctype = controller_type(spec["type"])
        try:
            table = {"name": spec["name"], "type": spec["type"],
                     **ctype.effective(robot, spec, q0, given, sample_time)}
            ctrl = ctype.build(robot, table, context)
        except (GainError, ConfigError) as exc:
            raise ConfigError(f"{config.source}: controller {spec['name']!r} ([[controllers]] "
                              f"or the shared [{'], ['.join(ctype.shared_tables) or 'pid'}]): "
                              f"{exc}") from None
        if "pid" in ctype.shared_tables:  # the Cartesian PID's PD: stable as sampled there?
            warn_sampled_loop(robot, spec["name"], np.asarray(table["kp"], dtype=float),
                              np.asarray(table["kd"], dtype=float), sample_time, q0,
                              table.get("joint_damping"), given)
        controllers.append(table)
        logged: dict[str, Any]
        if tracked:  # the true error: the task on the plant's own kinematics
            logged = {"task": task_of(RobotRef.from_table(config.robot), robot, plant.model)}
        else:
            logged = {"task_position": TaskKinematics(robot, plant.model).position}
        bar = _progress_bar(ctrl.name, duration, sample_time) if progress else None
        try:
            res = simulate(plant, ctrl, trajectory, duration, q0, **logged,
                           encoder=encoder, seed=seed, on_divergence=on_divergence,
                           max_samples=max_samples,
                           progress=None if bar is None else bar.update_to)
        finally:
            if bar is not None:
                bar.close()
        res.meta.update(_meta(config, robot, q0, table, sample_time, task))
        res.meta["backend"] = {"requested": backend, "controller": getattr(ctrl, "backend", ""),
                               "plant": getattr(plant, "backend", "")}
        guard_time = getattr(ctrl, "guard_time", None)
        if guard_time is not None:  # docs/method.md, the guard
            res.meta["guard_tripped_at"] = guard_time
        rearm_time = getattr(ctrl, "rearm_time", None)
        if rearm_time is not None:
            res.meta["guard_rearmed_at"] = rearm_time
            res.meta["guard_events"] = [[time, what]
                                        for time, what in getattr(ctrl, "guard_events", ())]
        results[ctrl.name] = res
        if res.status == "interrupted":
            break
    joints = JointInfo.of(robot)
    labels = labels_of(robot, task)
    summaries = {name: summarize(res, labels, joints) for name, res in results.items()}
    effective = effective_config(config, robot, controllers, duration, task, backend)
    return ExperimentRun(config, robot, q0, results, summaries, effective, task)


@contextlib.contextmanager
def _where(config: ExperimentConfig, table: str) -> Iterator[None]:
    """Errors of a table's values name the file and the table (when they do not already)."""
    try:
        yield
    except (ConfigError, TrajectoryError) as exc:
        text = str(exc)
        if text.startswith(config.source):
            raise
        raise type(exc)(f"{config.source}: [{table}] {text}") from None


def effective_config(config: ExperimentConfig, robot: RobotModel, controllers: list[dict],
                     duration: float, task: Task | None = None,
                     backend: str | None = None) -> str:
    """The TOML of what ran: every table with the schema's defaults filled in, the robot with
    the frame, axes and locks it used, each controller with its complete gains."""
    data: dict[str, Any] = {}
    for table in ("experiment", "control", "plant", "output"):
        given = {"experiment": {**config.experiment, "name": config.name, "duration": duration},
                 "control": config.control if backend is None
                 else {**config.control, "backend": backend}, "plant": config.plant,
                 "output": config.output}[table]
        filled = {k.name: k.default for k in SCHEMA[table]
                  if k.default is not None and k.kind != "a table"}
        filled.update(given)
        data[table] = filled
    data["robot"] = {**_robot_table(config, robot, task),
                     **{k: v for k, v in config.robot.items() if k in ("q0", "q0_deg")}}
    data["trajectory"] = config.trajectory
    data["controllers"] = controllers
    header = (f"# What ran: {config.source}, with every default filled in (ocr "
              f"{__version__}).\n# `ocr run` accepts this file as it is.\n\n")
    return header + dumps_toml({k: data[k] for k in ("experiment", "robot", "control",
                                                     "trajectory", "plant", "output",
                                                     "controllers")})


def _robot_table(config: ExperimentConfig, robot: RobotModel, task: Task | None) -> dict:
    """The ``[robot]`` table of what ran: frame, locks and axes resolved (an orientation or pose
    task: its type and its axes, ``"x y z rx ry rz"``)."""
    ref = RobotRef.from_table(config.robot)
    axes = None if task is None or task.kind == "position" else task_axes_text(task)
    return ref.resolved(robot, axes).to_table()


def _meta(config: ExperimentConfig, robot: RobotModel, q0, table: dict, sample_time,
          task: Task | None = None) -> dict:
    extra = {} if task is None or task.kind == "position" else {"task": task_record(task)}
    return {
        "experiment": config.name,
        "robot": _robot_table(config, robot, task), **extra,
        "q0": np.asarray(q0).tolist(),
        "controller": {k: (np.asarray(v).tolist() if isinstance(v, (list, tuple, np.ndarray))
                           else v) for k, v in table.items()},
        "sample_time": sample_time, "torque_limit": config.control.get("torque_limit"),
    }


class _LogProgress:
    """Progress off the terminal (a log, a pipe): one line per run when it ends, instead of a
    bar's carriage-return frames."""

    def __init__(self, name: str, duration: float, stream: TextIO) -> None:
        self.name, self.duration, self.stream = name, duration, stream
        self.done, self.total, self.start = 0, 0, time.perf_counter()

    def update_to(self, k: int, total: int) -> None:
        self.done, self.total = k, total

    def close(self) -> None:
        share = self.done / self.total if self.total else 0.0
        print(f"{self.name}: {share * self.duration:.2f} of {self.duration:g} s simulated in "
              f"{time.perf_counter() - self.start:.1f} s", file=self.stream, flush=True)


def _progress_bar(name: str, duration: float, sample_time: float, stream=None):
    """A tqdm bar on a terminal, else one line per run (see :class:`_LogProgress`)."""
    stream = sys.stderr if stream is None else stream
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return _LogProgress(name, duration, stream)
    from tqdm import tqdm

    class _Bar(tqdm):
        def update_to(self, k: int, total: int) -> None:
            self.total = total
            self.update(k - self.n)

    steps = int(round(duration / sample_time)) + 1
    return _Bar(desc=f"{name:>8s}", total=steps, unit=" samples", leave=False,
                dynamic_ncols=True, file=stream)


def save_experiment(run: ExperimentRun, out_dir: str | Path, *, overwrite: bool = False,
                    plots: bool = True) -> Path:
    """Write the results folder (time series, summary, config, figures) atomically; a Ctrl-C
    (or SIGTERM/SIGHUP) while the figures are drawn or the folder is written waits for it."""
    from ocr.experiments.results import write_results
    from ocr.lifecycle import saving

    with saving(f"the results to {Path(out_dir).absolute()}"):
        extra: dict[str, bytes] = {}
        if plots:
            extra = _figures(run)
        return write_results(out_dir, run.results, axes=run.labels,
                             joint_names=run.robot.joint_names,
                             config_text=run.effective or run.config.text,
                             extra_files=extra, overwrite=overwrite,
                             joint_info=JointInfo.of(run.robot))


def _figures(run: ExperimentRun) -> dict[str, bytes]:
    import tempfile

    from ocr.experiments.plots import plot_all

    bound = run.config.control.get("torque_limit")
    with tempfile.TemporaryDirectory() as tmp:
        paths = plot_all(run.results, run.labels, run.robot.joint_names, Path(tmp),
                         bound=bound, torque_units=JointInfo.of(run.robot).units("torque"))
        return {f"figures/{p.name}": p.read_bytes() for p in paths}
