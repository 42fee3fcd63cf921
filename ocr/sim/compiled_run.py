"""A whole closed-loop run in compiled chunks: :func:`ocr.sim.simulate.simulate`'s loop in C++.

``ocr._native.ClosedLoop`` (src/native/run.cpp) runs samples k0..k1 of the loop in one call:
the controller's compiled period (the optimal controller's, :mod:`ocr.control.compiled`, or the
PID's, :mod:`ocr.control.compiled_pid`), the log row, the compiled plant's RK4 period and the
state check, with the Gauss-Newton guard's bookkeeping. The targets are sampled beforehand, per
chunk (:meth:`ocr.sim.trajectories.TaskTrajectory.sample`, vectorised where the trajectory
has it). :func:`simulate` runs it in chunks that end where the Python loop calls
``progress``, so Ctrl-C, progress and divergence behave as in the Python loop.

:func:`plan` says whether a run can go this way, and why not: it needs the compiled plant
(:class:`~ocr.sim.plant.Plant`, friction and end stops included), a position
task logged by the library's own ``task_position`` (``TaskKinematics.position`` or
``PositionTask.measure``) or an orientation or pose task (its log: :mod:`ocr.sim.compiled_log`),
and a controller whose period is compiled for that task; the encoder is any
:class:`~ocr.sim.plant.Encoder` (its noise drawn here, in the Python loop's order: the same
measurements). Anything else runs the
Python loop. A sample the C++ period hands back (a non-finite value, a runaway, the guard's trip)
is run by the Python loop, and so is the rest of the run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from ocr.backend import compiled_module
from ocr.control import updates
from ocr.control.base import Controller, ControlSignals
from ocr.control.optimal import OnlineOptimalController
from ocr.control.pid import CartesianPID
from ocr.kinematics.task import TaskKinematics
from ocr.kinematics.tasks.position import PositionTask
from ocr.sim import compiled_log
from ocr.sim.plant import Encoder, Plant
from ocr.sim.task_paths import TaskLog
from ocr.sim.trajectories import TaskTrajectory

__all__ = ["CompiledRun", "plan"]

_LOGGERS = {TaskKinematics.position: lambda k: (k.model, k.frame_id, k.axes),
            PositionTask.measure: lambda k: (k.model, k.frame_id, k.linear.axes)}
"""The library's task-position functions the C++ log reproduces: (model, frame, axes) of each."""
_PLANT_STEP = Plant.step


def _logger(task_position: Callable | None, task: Any) -> tuple | None:
    fn = task_position
    if fn is None and task is not None and task.kind == "position":
        fn = task.measure
    owner, func = getattr(fn, "__self__", None), getattr(fn, "__func__", None)
    for original, parts in _LOGGERS.items():
        if func is original and type(owner) in (TaskKinematics, PositionTask):
            return parts(owner)
    return None


def _native_period(controller: Controller) -> tuple[Any, str]:
    """(the controller's C++ period, "") or (None, why not)."""
    if type(controller) is OnlineOptimalController:
        if controller.backend != "compiled" or controller._compiled is None:
            return None, controller.backend_note or "the Python controller backend"
        return controller._compiled.native, ""
    if type(controller) is CartesianPID:
        from ocr.control.compiled_pid import native_pid, unsupported

        if controller.backend != "compiled":
            return None, controller.backend_note or "the Python controller backend"
        why = unsupported(controller)
        if why is not None:
            return None, f"{why} not compiled"
        module = compiled_module()
        assert module is not None  # (checked by plan)
        try:
            return native_pid(module, controller), ""
        except TypeError:  # (PidPeriod without the task kind)
            return None, "an extension built before the compiled pose PID (rebuild it)"
    return None, f"a {type(controller).__name__} controller (not compiled)"


def _tracked(task: Any, tlog: TaskLog | None, controller: Controller, steps: int,
             plant: Any) -> tuple[compiled_log.TrackedLog | None, str]:
    """(the log of an orientation or pose task, "") or (None, why not)."""
    why = compiled_log.unsupported(task)
    if why is not None or tlog is None:
        return None, why or "an orientation or pose task without its TaskLog"
    if task.model.nq != plant.model.nq or task.model.nv != plant.model.nv:
        return None, "a task on a model of another size"
    ctask: Any = getattr(controller, "task", None)
    if type(ctask) is not type(task) or ctask.m != task.m:
        return None, "a controller on another task than the logged one"
    module = compiled_module()
    chunk = min(steps, 501)  # (simulate's longest chunk: _next_stop)
    return compiled_log.TrackedLog(task, tlog, chunk, getattr(module, "log3_rows", None)), ""


def plan(plant: Any, controller: Controller, trajectory: Callable, task_position: Callable | None,
         task: Any, encoder: Encoder, max_velocity: float, rng: np.random.Generator,
         tlog: TaskLog | None = None, steps: int = 0) -> tuple[CompiledRun | None, str]:
    """(the compiled run, "") or (None, why the Python loop runs); ``rng`` draws the encoder's
    noise, in the Python loop's order; an orientation or pose task needs the run's ``tlog`` and
    its ``steps``."""
    module = compiled_module()
    if module is None:
        return None, "the compiled backend is unavailable"
    if not hasattr(module, "ClosedLoop"):
        return None, "an extension built before the compiled loop (rebuild it)"
    if type(plant) is not Plant:
        return None, f"a {type(plant).__name__} plant"
    if plant._native is None or type(plant).step is not _PLANT_STEP:
        return None, plant.backend_note or "the Python plant backend"
    if not (encoder.exact or hasattr(module.ClosedLoop, "set_encoder")):
        return None, "a non-exact encoder (an extension built before the compiled encoder)"
    tracked = None
    if task is not None and task.kind != "position":
        if not hasattr(module.ClosedLoop, "set_tracked"):
            return None, "an extension built before the compiled pose log (rebuild it)"
        tracked, why = _tracked(task, tlog, controller, steps, plant)
        if tracked is None:
            return None, why
        logger: tuple | None = (task.model, task.frame_id, [0])
    else:
        logger = _logger(task_position, task)
    if logger is None:
        return None, "a task_position other than the library's"
    if logger[0].nq != plant.model.nq or logger[0].nv != plant.model.nv:
        return None, "a task_position on a model of another size"
    native, why = _native_period(controller)
    if native is None:
        return None, why
    run = CompiledRun(module, native, plant, controller, trajectory, logger, max_velocity)
    if tracked is not None:
        run.track(tracked)
    if not encoder.exact:
        run.measure_with(encoder, plant.model, rng)
    return run, ""


class CompiledRun:
    """One run's compiled loop and the controller's state it keeps in step (built by
    :func:`plan`)."""

    def __init__(self, module: Any, native: Any, plant: Plant, controller: Controller,
                 trajectory: Callable, logger: tuple, max_velocity: float) -> None:
        self.controller: Any = controller  # (this module keeps both controllers' state)
        self.trajectory, self.dt = trajectory, controller.sample_time
        optimal = isinstance(controller, OnlineOptimalController)
        params = controller.params if isinstance(controller, OnlineOptimalController) else None
        window = params.guard_window if params is not None and params.guarded else 0
        fast = params.guard_fast_window if params is not None and params.guarded else 0
        model, frame, axes = logger
        self.loop = module.ClosedLoop(native, plant._native, model, int(frame),
                                      [int(a) for a in axes], float(self.dt),
                                      float(max_velocity), int(window), int(fast),
                                      float(updates.GUARD_GROWTH), int(updates.GUARD_RISES))
        self.optimal, self.m, self.n = optimal, controller.m, controller.n
        self.previous = np.zeros(native.state_size)
        self.signals = np.zeros(native.signal_size)
        self.encoder: Encoder | None = None
        self.rng: Any = None
        self.measured = self._none = np.zeros(0)
        self.tracked: compiled_log.TrackedLog | None = None

    def track(self, tracked: compiled_log.TrackedLog) -> None:
        """Log an orientation or pose task (:mod:`ocr.sim.compiled_log`)."""
        value, rate = compiled_log.SIZES[tracked.kind]
        self.loop.set_tracked(int(self.m), value, rate)
        self.tracked = tracked

    def measure_with(self, encoder: Encoder, model: Any, rng: np.random.Generator) -> None:
        """Measure through ``encoder`` (:func:`ocr.sim.simulate._measure`): quantised in C++,
        the noise drawn here per chunk from ``rng`` in the Python loop's order (each sample's
        position noise, then its velocity noise), so the measurements are the Python loop's."""
        step = 2.0 * np.pi / encoder.counts_per_rev if encoder.counts_per_rev else 0.0
        self.loop.set_encoder(model, pin.neutral(model).tolist(), float(step),
                              bool(encoder.position_noise), bool(encoder.velocity_noise),
                              bool(encoder.velocity_from_positions))
        self.encoder, self.rng = encoder, rng
        self.measured = np.zeros(model.nq + 1)  # (whether there is a previous one, its q)

    @property
    def previous_measurement(self) -> np.ndarray | None:
        """The last sample's measured q (the Python loop's ``q_meas_prev``), or None."""
        return self.measured[1:].copy() if self.measured.size and self.measured[0] else None

    def _noise(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``samples`` samples' (position, velocity) noise, flattened."""
        enc, n = self.encoder, self.n
        if enc is None or not (enc.position_noise or enc.velocity_noise):
            return self._none, self._none
        width = n * (bool(enc.position_noise) + bool(enc.velocity_noise))
        draws = self.rng.standard_normal((samples, width))
        position = draws[:, :n] * enc.position_noise if enc.position_noise else self._none
        velocity = draws[:, width - n:] * enc.velocity_noise if enc.velocity_noise \
            else self._none
        return position.reshape(-1), velocity.reshape(-1)

    def _load(self) -> tuple[np.ndarray, int, np.ndarray]:
        """The controller's state: (packed, samples, guard as 9 floats)."""
        ctrl = self.controller
        if not self.optimal:
            return np.array(ctrl.z, dtype=float), 0, np.zeros(len(updates.GUARD_OFF))
        ctrl._compiled._check_rest()  # (a rest posture moved by reset or set_rest)
        packed = ctrl._packed
        if packed is None:
            state = ctrl._state
            packed, samples, guard = ctrl._compiled.pack(state), state.samples, state.guard
        else:
            packed, samples, guard = packed.copy(), ctrl._samples, ctrl._guard
        return packed, int(samples), np.array(guard, dtype=float)

    def _store(self, state: np.ndarray, samples: int, guard: np.ndarray,
               saturated: np.ndarray) -> None:
        """The controller's state after the chunk's samples, as its own step leaves it."""
        ctrl, sig, m, n = self.controller, self.signals, self.m, self.n
        parts = [sig[:m], sig[m:2 * m], sig[2 * m:3 * m], sig[3 * m:3 * m + n],
                 sig[3 * m + n:3 * m + 2 * n], sig[3 * m + 2 * n:3 * m + 3 * n]]
        e, edot, force, tau_task, tau_o, tau = (p.copy() for p in parts)
        cost = float(sig[3 * m + 3 * n])
        if not self.optimal:
            ctrl.z = state
            ctrl._signals = ControlSignals(e, edot, force, tau_task, ctrl._zero, tau,
                                           saturated, 0.0)
            return
        as_guard = (float(guard[0]), float(guard[1]), float(guard[2]), int(guard[3]),
                    float(guard[4]), float(guard[5]), float(guard[6]), int(guard[7]),
                    bool(guard[8]))
        ctrl._signals = ControlSignals(e, edot, force, tau_task, tau_o, tau, saturated, cost)
        ctrl._gradient = sig[3 * m + 3 * n + 1:].copy()
        ctrl._packed, ctrl._samples, ctrl._guard, ctrl._state = state, samples, as_guard, None
        # (the guard of the sample's state is the chunk's last: only its sensitivities are read)
        ctrl._sample_packed = (self.previous.copy(), samples - 1, as_guard)
        ctrl._sample_state = None

    def chunk(self, k0: int, k1: int, steps: int, q: np.ndarray, v: np.ndarray,
              log: dict[str, np.ndarray]) -> tuple[int, int]:
        """Samples k0..k1 into ``log`` (q, v updated in place): (code, done) as
        ``ClosedLoop.run``, or (1, k0) when the trajectory gave targets of another shape."""
        times = np.arange(k0, k1) * self.dt
        tracked = self.tracked
        if tracked is not None:
            if not tracked.load(k0, times, self.trajectory):
                return 1, k0
            size = k1 - k0  # (the chunk's rows)
            code, done = self._run(k0, k1, steps, q, v, log, tracked.value[:size].reshape(-1),
                                   tracked.rate[:size].reshape(-1),
                                   tracked.placement[:size].reshape(-1))
            tracked.write(k0, done, log)
            return code, done
        if isinstance(self.trajectory, TaskTrajectory):
            x, xd, _ = self.trajectory.sample(times)
        else:
            targets = [self.trajectory(float(t)) for t in times]
            x = np.array([tg.x for tg in targets], dtype=float)
            xd = np.array([tg.xd for tg in targets], dtype=float)
        if np.shape(x) != (k1 - k0, self.m) or np.shape(xd) != (k1 - k0, self.m):
            return 1, k0
        log["x_d"][k0:k1], log["xd_d"][k0:k1] = x, xd
        return self._run(k0, k1, steps, q, v, log, log["x_d"].reshape(-1),
                         log["xd_d"].reshape(-1), log["x"].reshape(-1))

    def _run(self, k0: int, k1: int, steps: int, q: np.ndarray, v: np.ndarray,
             log: dict[str, np.ndarray], values: np.ndarray, rates: np.ndarray,
             xs: np.ndarray) -> tuple[int, int]:
        """The C++ over samples k0..k1: the targets (values, rates) and the x log (xs) flat."""
        state, samples, guard = self._load()
        saved = None if self.rng is None else self.rng.bit_generator.state
        position, velocity = self._noise(k1 - k0)
        flat = {key: value.reshape(-1) for key, value in log.items()}
        code, done = self.loop.run(
            k0, k1, steps, samples, q, v, state, self.previous, guard, self.signals,
            values, rates, flat["t"], flat["q"], flat["v"], xs, flat["e"],
            flat["edot"], flat["tau"], flat["tau_task"], flat["tau_o"], flat["saturated"],
            flat["cost"], position, velocity, self.measured)
        if code == 1 and saved is not None:  # the Python loop draws from this sample on
            self.rng.bit_generator.state = saved
            self._noise(done - k0)
        if done > k0:  # (the C++ commits a sample's state only once its row is logged)
            self._store(state, samples + (done - k0), guard, log["saturated"][done - 1].copy())
        return int(code), int(done)
