"""The closed loop: a controller at its sample period, a plant in between, and a log.

Data flow per sample k: true state (q, v) → measurement (encoder) → controller (torque, held)
→ plant over one period. Everything is logged at the samples.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ocr.control.base import AnyTarget, Controller
from ocr.exceptions import ConfigError, DivergenceError
from ocr.kinematics.tasks import Task
from ocr.numerics import all_finite
from ocr.sim import compiled_run
from ocr.sim.budget import check_budget
from ocr.sim.plant import Encoder
from ocr.sim.protocol import SimulatedPlant

__all__ = ["SimResult", "Trajectory", "simulate"]

Trajectory = Callable[[float], AnyTarget]
"""A desired task motion: time [s] → the task's target (:data:`~ocr.control.base.AnyTarget`)."""


@dataclass
class SimResult:
    """Time series of one closed-loop run, sampled at the control period.

    Attributes:
        controller: Controller name.
        t: Sample times [s], of shape (K,).
        q: True configurations, of shape (K, nq).
        v: True joint velocities [rad/s], of shape (K, n).
        x: True task positions [m], of shape (K, m); an orientation or pose task's rotational
            columns hold the rotation from the start orientation [rad]
            (:class:`~ocr.sim.task_paths.TaskLog`).
        x_d: Desired task positions [m], of shape (K, m) (rotational columns: as ``x``).
        xd_d: Desired task velocities [m/s], of shape (K, m) (rotational: ω_d [rad/s]).
        e: Task errors as the controller saw them [m, rad], of shape (K, m).
        edot: Their rates as the controller saw them [m/s, rad/s], of shape (K, m).
        tau: Applied torques [N m], of shape (K, n).
        tau_task: Feedback torque (``J^T F_PID``) [N m], of shape (K, n).
        tau_o: Optimal torque [N m], of shape (K, n).
        saturated: Saturated joints, boolean of shape (K, n).
        cost: Instantaneous cost I, of shape (K,).
        wall_time: Wall-clock duration of the run [s].
        status: ``"completed"``, ``"interrupted"`` or ``"diverged"``.
        message: Why the run stopped early, or empty.
        meta: Free-form run metadata (robot, axes, frame, gains, task, ...).
        e_true: Orientation and pose tasks: the true task error, the task evaluated on the
            plant's own kinematics at the true q [m, rad], of shape (K, m); None for a position
            task (its true error is ``x_d − x``).
        pose_d: Orientation and pose tasks: the target's position [m] and rotation
            (row-major), of shape (K, 12); else None.
        angle: Orientation and pose tasks: the true rotation angle ``|log(R_d Rᵀ)|`` over all
            three axes [rad], of shape (K,); else None.
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    xd_d: np.ndarray
    e: np.ndarray
    edot: np.ndarray
    tau: np.ndarray
    tau_task: np.ndarray
    tau_o: np.ndarray
    saturated: np.ndarray
    cost: np.ndarray
    wall_time: float = 0.0
    status: str = "completed"
    message: str = ""
    meta: dict = field(default_factory=dict)
    e_true: np.ndarray | None = None
    pose_d: np.ndarray | None = None
    angle: np.ndarray | None = None

    @property
    def true_error(self) -> np.ndarray:
        """The true task error [m, rad], of shape (K, m): ``x_d − x`` for a position task,
        :attr:`e_true` for the others."""
        return self.x_d - self.x if self.e_true is None else self.e_true


def _measure(model: pin.Model, encoder: Encoder, q: np.ndarray, v: np.ndarray,
             q_prev_meas: np.ndarray | None, dt: float, rng: np.random.Generator):
    if encoder.exact:
        return q, v
    angles = pin.difference(model, pin.neutral(model), q)
    if encoder.counts_per_rev:
        step = 2.0 * np.pi / encoder.counts_per_rev
        angles = np.round(angles / step) * step
    if encoder.position_noise:
        angles = angles + rng.normal(0.0, encoder.position_noise, angles.shape)
    q_meas = pin.integrate(model, pin.neutral(model), angles)
    if encoder.velocity_from_positions:
        v_meas = (np.zeros_like(v) if q_prev_meas is None
                  else pin.difference(model, q_prev_meas, q_meas) / dt)
    else:
        v_meas = v.copy()
    if encoder.velocity_noise:
        v_meas = v_meas + rng.normal(0.0, encoder.velocity_noise, v.shape)
    return q_meas, v_meas


def _state_ok(q: np.ndarray, v: np.ndarray, max_velocity: float) -> bool:
    """Whether q and v are finite and every |v_i| < max_velocity."""
    return all_finite(q, v) and max(map(abs, v.tolist())) < max_velocity


def _runaway(max_velocity: float, t: float) -> str:
    return (f"joint velocity ran away (|v| > {max_velocity:g} rad/s or m/s, or non-finite) at "
            f"t = {t:.4f} s; lower the gains or the sample time")


def _next_stop(done: int, steps: int) -> int:
    """The sample count after which the Python loop next calls ``progress``."""
    return min(steps, 1 if done == 0 else (done - 1) // 500 * 500 + 501)


def simulate(
    plant: SimulatedPlant,
    controller: Controller,
    trajectory: Trajectory,
    duration: float,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    task_position: Callable[[np.ndarray], np.ndarray] | None = None,
    task: Task | None = None,
    encoder: Encoder | None = None,
    seed: int = 0,
    on_divergence: str = "raise",
    max_velocity: float = 1e3,
    progress: Callable[[int, int], None] | None = None,
    max_samples: int | None = None,
) -> SimResult:
    """Run the closed loop for ``duration`` seconds.

    Args:
        plant: The simulated robot (:class:`~ocr.sim.protocol.SimulatedPlant`: the
            Pinocchio or the MuJoCo plant, or a user's own).
        controller: The controller (reset here).
        trajectory: Desired task motion.
        duration: Simulated time [s].
        q0: Initial configuration, of shape (nq,).
        v0: Initial velocity [rad/s], default zero.
        task_position: True task position of a configuration (for the log of a position
            task), e.g. ``TaskKinematics(robot, plant.model).position``.
        task: The task evaluated on the plant's own model (``make_task(kind, robot, axes,
            model=plant.model)``), for the true error of the log. An orientation or pose task
            needs it (the trajectory then gives its targets); a position task may give it
            instead of ``task_position``.
        encoder: Measurement model; default exact.
        seed: Seed of the measurement noise.
        on_divergence: ``"raise"`` a :class:`DivergenceError`, or ``"stop"`` and return the
            samples so far with status ``"diverged"``.
        max_velocity: Joint speed [rad/s] above which the run is declared runaway.
        progress: Called as ``progress(k, K)`` every few hundred samples.
        max_samples: Cap on the run's samples (default :data:`ocr.sim.budget.MAX_SAMPLES`),
            checked with the log's memory before anything is allocated.

    Ctrl-C stops the run and returns what was computed with status ``"interrupted"``. A
    non-finite value anywhere in the loop is a divergence, reported once with the time and the
    quantity (numpy's floating-point warnings are silenced inside the loop).

    The loop runs compiled, in chunks (:mod:`ocr.sim.compiled_run`), when the plant, the
    encoder, the task's log and the controller allow it, else in Python; the result's
    ``meta["loop"]`` says which (``"compiled"`` or ``"python"``) and ``meta["loop_note"]`` why
    Python ran (or from which sample), empty otherwise.

    Raises:
        ConfigError: bad arguments, or a run beyond the caps of :mod:`ocr.sim.budget`.
    """
    tracked = task is not None and task.kind != "position"
    if task_position is None:
        if task is None:
            raise ConfigError("simulate needs task_position or task (the task on the plant's "
                              "model) for the log")
        if not tracked:
            task_position = task.measure
    if on_divergence not in ("raise", "stop"):
        raise ConfigError(f"on_divergence {on_divergence!r} must be 'raise' or 'stop'")
    if not (duration >= 0 and np.isfinite(duration)):
        raise ConfigError(f"duration must be a number of seconds >= 0, got {duration!r}")
    dt = controller.sample_time
    n, m, nq = controller.n, controller.m, plant.model.nq
    if duration > 0:
        steps = check_budget(duration, dt, nq=nq, nv=n, m=m,
                             substeps=int(plant.substeps),
                             max_samples=max_samples).samples
    else:
        steps = 1
    log = {
        "t": np.zeros(steps), "q": np.zeros((steps, nq)), "v": np.zeros((steps, n)),
        "x": np.zeros((steps, m)), "x_d": np.zeros((steps, m)), "xd_d": np.zeros((steps, m)),
        "e": np.zeros((steps, m)), "edot": np.zeros((steps, m)), "tau": np.zeros((steps, n)),
        "tau_task": np.zeros((steps, n)), "tau_o": np.zeros((steps, n)),
        "saturated": np.zeros((steps, n), dtype=bool), "cost": np.zeros(steps),
    }
    if tracked:
        log.update({"e_true": np.zeros((steps, m)), "pose_d": np.zeros((steps, 12)),
                    "angle": np.zeros(steps)})
    encoder = encoder or Encoder()
    rng = np.random.default_rng(seed)
    q = np.array(q0, dtype=float)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    controller.reset(q, v)
    status, message, done = "completed", "", 0
    q_meas_prev = None
    # The loop is the hot path: bind the log columns, bound methods and flags to locals.
    t_log, q_log, v_log, x_log = log["t"], log["q"], log["v"], log["x"]
    xd_log, xdd_log, e_log, edot_log = log["x_d"], log["xd_d"], log["e"], log["edot"]
    tau_log, task_log, tau_o_log = log["tau"], log["tau_task"], log["tau_o"]
    sat_log, cost_log = log["saturated"], log["cost"]
    exact, model = encoder.exact, plant.model
    ctrl_step, plant_step = controller.step, plant.step
    logged_task = task if tracked else None  # (the true error of an orientation or pose task)
    tracked_log = None
    if logged_task is not None:
        from ocr.sim.task_paths import TaskLog

        task = logged_task
        task.measure(np.asarray(q0, dtype=float))
        tlog = tracked_log = TaskLog(task, task.data.oMf[task.frame_id].copy())
        true_log, pose_log, angle_log = log["e_true"], log["pose_d"], log["angle"]
        task_data, fid = task.data, task.frame_id
    runner, note = compiled_run.plan(plant, controller, trajectory, task_position, task,
                                     encoder, max_velocity, rng, tracked_log, steps)
    start = time.perf_counter()
    floating = np.errstate(all="ignore")  # non-finite values are caught as divergence below
    floating.__enter__()
    try:
        first = 0
        if runner is not None:  # the compiled loop, in chunks that end at the progress calls
            q, v = q.copy(), v.copy()  # (updated in place)
            while done < steps:
                code, done = runner.chunk(done, _next_stop(done, steps), steps, q, v, log)
                if code == 2:
                    raise DivergenceError(_runaway(max_velocity, (done - 1) * dt + dt))
                if code == 1:  # the Python loop runs this sample (an error, the guard) and on
                    note = f"the Python loop from sample {done} (handed back by the period)"
                    break
                if progress is not None:
                    progress(done, steps)
            first, q_meas_prev = done, runner.previous_measurement
        for k in range(first, steps):
            t = k * dt
            target = trajectory(t)
            if exact:
                q_meas, v_meas = q, v
            else:
                q_meas, v_meas = _measure(model, encoder, q, v, q_meas_prev, dt, rng)
            q_meas_prev = q_meas
            tau = ctrl_step(t, q_meas, v_meas, target)
            sig = controller.signals
            t_log[k] = t
            q_log[k], v_log[k] = q, v
            if logged_task is not None:
                true_log[k] = logged_task.error(q, target)
                placement = task_data.oMf[fid]  # the pass of task.error, at q
                x_log[k] = tlog.actual(placement)
                xd_log[k], xdd_log[k], pose_log[k] = tlog.desired(target)  # type: ignore[arg-type]
                angle_log[k] = tlog.angle(target, placement)  # type: ignore[arg-type]
            elif task_position is not None:  # (always, on a position task: checked above)
                x_log[k] = task_position(q)
                xd_log[k], xdd_log[k] = target.x, target.xd  # type: ignore[union-attr]
            e_log[k], edot_log[k] = sig.e, sig.edot
            tau_log[k], task_log[k], tau_o_log[k] = tau, sig.tau_task, sig.tau_o
            sat_log[k], cost_log[k] = sig.saturated, sig.cost
            done = k + 1
            if done < steps:
                q, v = plant_step(q, v, tau, dt)
                if not _state_ok(q, v, max_velocity):
                    raise DivergenceError(_runaway(max_velocity, t + dt))
            if progress is not None and (k % 500 == 0 or done == steps):
                progress(done, steps)
    except DivergenceError as exc:
        if on_divergence == "raise":
            raise
        status, message = "diverged", str(exc)
    except KeyboardInterrupt:
        status, message = "interrupted", "interrupted by the user (Ctrl-C)"
    finally:
        floating.__exit__(None, None, None)
    wall = time.perf_counter() - start
    meta = {"loop": "python" if runner is None else "compiled", "loop_note": note}
    return SimResult(controller=controller.name, wall_time=wall, status=status, message=message,
                     meta=meta,
                     **{key: value[:done] for key, value in log.items()})  # type: ignore[arg-type]
