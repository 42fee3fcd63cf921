"""Run a study: execute its runs (skipping those already in the results), one tidy CSV row each.

The output folder holds ``results.csv`` (one row per run, appended and flushed as each run
finishes, so a crash loses at most the runs in flight), ``study.toml`` (a copy of the study
file), ``runs/<run_id>.toml`` (each run's experiment, for ``ocr run``), ``.ocr.study.json``
(which study the folder holds, :mod:`ocr.studies.identity`) and ``.ocr.lock`` (one writer at a
time, :mod:`ocr.studies.folder_lock`). Running the study
again resumes: runs whose id is in the CSV are not redone, and a half-written last line is
dropped. Errors are in metres, torques in N m, times in seconds.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat as _stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ocr.exceptions import DivergenceError, OcrError, ResultsError
from ocr.experiments.config import tomllib
from ocr.experiments.summary import RunSummary, axis_unit
from ocr.safe_paths import open_no_follow
from ocr.studies.executors import Executor, make_executor
from ocr.studies.faults import unexpected_message
from ocr.studies.folder_lock import FolderLock
from ocr.studies.identity import StudyIdentity, check_study_folder, record_study, refuse_run_folder
from ocr.studies.metrics import JointLimitMargin, Manipulability, NullSpaceDrift, TorqueEffort
from ocr.studies.results_csv import ResultsFile, read_results
from ocr.studies.study import MAX_RUNS, RunSpec, Study

__all__ = ["METRIC_COLUMNS", "ROTATION_COLUMNS", "TIMING_COLUMNS", "StudyResult", "default_out",
           "execute_run", "read_results", "result_columns", "run_study"]

TIMING_COLUMNS = ("run_time", "wall_time", "real_time_factor")
"""Columns that depend on the machine (everything else is deterministic)."""
_AXIS_COLUMNS = tuple(f"{stat}_{a}{half}" for a in "xyz" for stat in ("rms", "max")
                      for half in ("", "_2nd_half"))
METRIC_COLUMNS = (
    "robot", "controller", "controller_type", "status", "message", "samples", "duration",
    *TIMING_COLUMNS, "rms_error", "rms_error_2nd_half", *_AXIS_COLUMNS,
    "tau_rms_max", "tau_rms_mean", "tau_peak_max", "saturation_fraction", "n", "m", "redundancy",
    *(f"{prefix}_{f}" for prefix, record in (("null", NullSpaceDrift), ("limit", JointLimitMargin),
                                            ("manipulability", Manipulability),
                                            ("torque", TorqueEffort))
      for f in record._fields),
)
"""Columns after the run id, index and varied parameters (see docs/studies.md)."""
ROTATION_COLUMNS = tuple(f"{stat}_{a}{half}" for a in ("rx", "ry", "rz", "angle")
                         for stat in ("rms", "max") for half in ("", "_2nd_half"))
"""Columns a study with an orientation or pose task adds after the linear axes' ones: per
rotational axis and for the rotation angle ``|log(R_d Rᵀ)|``, the RMS and largest |error| [rad]
over the run and over its second half (an axis the task does not track is left empty)."""
RESULTS_FILE, STUDY_FILE, RUNS_DIR = "results.csv", "study.toml", "runs"


def _turns(run: RunSpec) -> bool:
    """Whether a run's task has rotational axes (an orientation or pose task); read from the
    run's TOML without validating it again."""
    robot = tomllib.loads(run.config_text).get("robot", {})
    return str(robot.get("task", "position")) in ("orientation", "pose")


def result_columns(study: Study, runs: list[RunSpec] | None = None) -> list[str]:
    """The CSV header of a study: ``run_id``, ``index``, the varied parameters, the metrics
    (with :data:`ROTATION_COLUMNS` after the linear axes' when any of its runs, default all of
    them, has an orientation or pose task; a position study's header is unchanged)."""
    runs = study.runs() if runs is None else runs
    metrics = list(METRIC_COLUMNS)
    if any(_turns(run) for run in runs):
        at = metrics.index(_AXIS_COLUMNS[-1]) + 1
        metrics[at:at] = ROTATION_COLUMNS
    return ["run_id", "index", *study.param_columns, *metrics]


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    return " ".join(str(value).split())  # one line, no stray whitespace


def _metrics(summary: RunSummary, result, robot) -> dict[str, Any]:
    from ocr.studies.metrics import redundancy_metrics

    row: dict[str, Any] = {k: getattr(summary, k) for k in (
        "status", "message", "samples", "duration", "wall_time", "real_time_factor")}
    for half in ("", "_2nd_half"):
        stat_names = ("rms", "max") if not half else ("rms_second_half", "max_second_half")
        # in metres: a rotational axis weighs scale × its error in rad (the task's weights)
        rms = [None if e is None or getattr(e, stat_names[0]) is None else
               getattr(e, stat_names[0]) * (1.0 if axis_unit(a) == "m" else summary.scale)
               for a, e in summary.error.items()]
        known = [r for r in rms if r is not None]
        row[f"rms_error{half}"] = (math.sqrt(sum(r * r for r in known))
                                   if len(known) == len(rms) else None)
        for a, stats in summary.error.items():
            for stat, attr in zip(("rms", "max"), stat_names, strict=True):
                row[f"{stat}_{a}{half}"] = getattr(stats, attr)
        if summary.rotation_angle is not None:  # [rad], an orientation or pose task
            for stat, attr in zip(("rms", "max"), stat_names, strict=True):
                row[f"{stat}_angle{half}"] = getattr(summary.rotation_angle, attr)
    tau_rms = [v for v in summary.torque_rms if v is not None]
    peaks = [v for v in summary.torque_peak if v is not None]
    row["tau_rms_max"] = max(tau_rms, default=None)
    row["tau_rms_mean"] = sum(tau_rms) / len(tau_rms) if tau_rms else None
    row["tau_peak_max"] = max(peaks, default=None)
    row["saturation_fraction"] = summary.saturation_any
    extra = redundancy_metrics(result, robot)
    row.update({k: v for k, v in extra.items() if k not in ("controller", "status")})
    return row


def execute_run(run: RunSpec) -> dict[str, str]:
    """Simulate one run and measure it: its CSV row (column → text).

    A run whose loop diverges has status ``"diverged"``, its message, and the metrics of the
    samples before the divergence (``samples`` tells how many); one that fails (bad input, an
    :class:`~ocr.exceptions.OcrError`, or any other exception but ``KeyboardInterrupt`` and
    ``SystemExit``, e.g. ``MemoryError``) has status ``"error"``, a one-line message and no
    metrics; one stopped by Ctrl-C ``"interrupted"`` (the runner does not record it).
    """
    from ocr.experiments.runner import run_experiment

    row: dict[str, Any] = {"run_id": run.run_id, "index": run.index, **run.params,
                           "robot": run.robot, "controller": run.controller,
                           "controller_type": run.controller_type}
    start = time.perf_counter()
    try:
        experiment = run_experiment(run.config(), on_divergence="stop")
    except DivergenceError as exc:  # raised outside the loop (none is expected)
        row.update(status="diverged", message=str(exc))
    except OcrError as exc:
        row.update(status="error", message=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # noqa: BLE001 - one bad run never blocks a study (not ^C, exit)
        row.update(status="error", message=unexpected_message(exc))
    else:
        name = next(iter(experiment.results))
        row.update(_metrics(experiment.summaries[name], experiment.results[name],
                            experiment.robot))
    row["run_time"] = time.perf_counter() - start
    return {key: _cell(value) for key, value in row.items()}


def _crash_row(run: RunSpec, message: str) -> dict[str, str]:
    """The row of a run whose worker process died running it (no metrics)."""
    row = {"run_id": run.run_id, "index": run.index, **run.params, "robot": run.robot,
           "controller": run.controller, "controller_type": run.controller_type,
           "status": "error", "message": f"WorkerDied: {message}"}
    return {key: _cell(value) for key, value in row.items()}


@dataclass(frozen=True)
class StudyResult:
    """The outcome of :func:`run_study`.

    Attributes:
        study: The study.
        out_dir: Its results folder.
        csv_path: ``out_dir / "results.csv"``.
        rows: One row per run of the study (in run order), as text by column.
        executed: Runs executed by this call.
        skipped: Runs found already done in the CSV.
    """

    study: Study
    out_dir: Path
    csv_path: Path
    rows: list[dict[str, str]]
    executed: int
    skipped: int


def _preflight(runs: list[RunSpec]) -> None:
    """Build each distinct robot and trajectory once, so that a typo fails before any run."""
    from ocr.experiments.runner import build_robot, build_task, initial_configuration
    from ocr.kinematics import TaskKinematics
    from ocr.sim.task_paths import make_task_trajectory
    from ocr.sim.trajectory_spec import make_trajectory

    seen = set()
    for run in runs:
        config = run.config()
        key = json.dumps([config.robot, config.trajectory], sort_keys=True, default=str)
        if key in seen:
            continue
        seen.add(key)
        try:
            robot = build_robot(config)
            q0 = initial_configuration(robot, config.robot)
            task = build_task(config, robot)
            if task.kind == "position":
                make_trajectory(config.trajectory, robot.m, TaskKinematics(robot).position(q0))
            else:
                task.measure(q0)
                make_task_trajectory(config.trajectory, task, task.data.oMf[task.frame_id])
        except OcrError as exc:
            raise type(exc)(f"{run.source} ({_describe(run.params)}): {exc}") from None


def _write_file(path: Path, text: str, *, replace: bool) -> None:
    """Write a file of the study folder whole or not at all (a temporary file renamed over
    it, under the folder's lock), never through a symbolic link planted there; an existing
    file is kept unless ``replace``.

    A sweep killed while writing in place left a truncated ``study.toml``, which the next
    sweep then refused as "not written by ocr" (tests/test_faults.py, the killed sweep).
    """
    if os.path.lexists(path):
        if not replace:
            return
        os.close(open_no_follow(path, os.O_RDONLY, "a study results folder", ResultsError))
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = open_no_follow(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, "a study results folder",
                        ResultsError)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)  # replaces a link itself, never its target
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _runs_folder(path: Path) -> None:
    """Make ``runs/``, refusing a symbolic link or a file of that name."""
    try:
        path.mkdir()
    except FileExistsError:
        pass
    if not _stat.S_ISDIR(os.lstat(path).st_mode):
        raise ResultsError(f"{path} is a symbolic link or a file, not a folder; ocr does not "
                           "follow links inside a study results folder: remove it or choose "
                           "another --out")


def _describe(params: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in params.items())


def default_out(study: Study) -> Path:
    """The results folder of a study when none is given: ``results/studies/<name>``."""
    return Path("results", "studies", study.name)


def run_study(study: Study, out_dir: str | Path | None = None, *, workers: int = 1,
              scheduler: str | None = None, executor: Executor | None = None,
              duration: float | None = None, limit: int | None = None,
              progress: bool = True, max_runs: int = MAX_RUNS) -> StudyResult:
    """Execute the runs of a study not yet in its results, appending a row per run.

    Args:
        study: The study.
        out_dir: Results folder (default ``results/studies/<name>``), created if needed.
        workers: Local processes (1: in this process).
        scheduler: Dask scheduler address (instead of local processes).
        executor: An executor to use instead of ``workers`` / ``scheduler`` (left open).
        duration: Override of every run's simulated time [s] (a quick check; the runs get other
            ids than the full ones).
        limit: Only the first ``limit`` runs (the others are not even built).
        progress: Show a progress bar over the runs (tqdm).
        max_runs: Refuse a study of more runs, before any is built.

    Raises:
        ConfigError: an invalid run. ResultsError: the folder is in use by another process
        (an OS file lock), holds another study or ``ocr run`` results, has a ``study.toml``
        that ocr did not write, or the CSV belongs to another study.
        ExecutorError: the executor cannot be set up. KeyboardInterrupt: Ctrl-C (the rows
        written so far are kept).
    """
    study.check_size(max_runs)  # from the sizes: a huge grid fails before a run is built
    runs = study.runs(duration=duration, limit=limit, max_runs=max_runs)
    # The identity holds the ids of the runs without --duration; with --limit, of those runs
    # only (a later sweep of more of them still matches: they share ids).
    plain = runs if duration is None else study.runs(limit=limit, max_runs=max_runs)
    identity = StudyIdentity.of(study, plain)
    out = Path(out_dir if out_dir is not None else default_out(study))
    try:
        store, todo = _run_in_folder(study, out, runs, identity, executor or (workers, scheduler),
                                     progress)
    except OSError as exc:  # a full disk, a folder gone read-only: one line, the rows kept
        where = f" ({exc.filename})" if exc.filename else ""
        raise ResultsError(f"the study stopped on a system error: {exc.strerror or exc}{where}; "
                           f"the rows already in {out / RESULTS_FILE} are kept: free disk space "
                           "or fix the folder, then run the same command to resume") from None
    by_id: dict[str, dict] = {}
    for row in store.rows:
        by_id.setdefault(row["run_id"], row)
    rows = [by_id[run.run_id] for run in runs if run.run_id in by_id]
    return StudyResult(study, out, out / RESULTS_FILE, rows, len(todo), len(runs) - len(todo))


def _run_in_folder(study: Study, out: Path, runs: list[RunSpec], identity: StudyIdentity,
                   executor: Executor | tuple[int, str | None], progress: bool
                   ) -> tuple[ResultsFile, list[RunSpec]]:
    """Lock the folder, check it, write its files and execute the runs not yet done."""
    out.mkdir(parents=True, exist_ok=True)
    refuse_run_folder(out)  # before the lock file is made in it
    lock = FolderLock(out, "study results folder").acquire()  # one writer per folder
    try:
        # Check the folder and open (and check) the CSV first: a folder holding another
        # study's results is refused before anything in it is touched.
        write_copy = check_study_folder(out, identity, RESULTS_FILE, STUDY_FILE)
        store = ResultsFile(out / RESULTS_FILE, result_columns(study, runs))
    except BaseException:
        lock.release()
        raise
    try:
        record_study(out, identity)
        if write_copy:
            _write_file(out / STUDY_FILE, study.text, replace=True)
        _runs_folder(out / RUNS_DIR)
        for run in runs:
            _write_file(out / RUNS_DIR / f"{run.run_id}.toml", run.config_text, replace=False)
        done = {row["run_id"] for row in store.rows}
        todo = [run for run in runs if run.run_id not in done]
        if todo:
            _preflight(todo)
            owned = isinstance(executor, tuple)
            runner = make_executor(*executor) if isinstance(executor, tuple) else executor
            _execute(todo, store, runner, close=owned, progress=progress, name=study.name)
    finally:
        store.close()
        lock.release()
    return store, todo


def _execute(todo: list[RunSpec], store: ResultsFile, executor: Executor, *, close: bool,
             progress: bool, name: str) -> None:
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc=name, unit="run", disable=not progress, dynamic_ncols=True)
    results = executor.map_unordered(execute_run, todo, on_crash=_crash_row)
    try:
        for row in results:
            if row["status"] == "interrupted":
                raise KeyboardInterrupt
            store.append(row)
            bar.set_postfix_str(f"{row['controller']} {row['status']}", refresh=False)
            bar.update()
    finally:
        getattr(results, "close", lambda: None)()
        bar.close()
        if close:
            executor.close()
