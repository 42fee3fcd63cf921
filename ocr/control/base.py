"""The controller interface: a discrete-time law from measured joint state and target to torque.

A controller runs at its own sample period ``sample_time`` [s]. At each sample it sees only the
measured ``q``, ``v`` and the Cartesian target, returns the torque to hold until the next
sample (zero-order hold), and advances its internal states (integrals, optimiser, sensitivities)
over that period. It never computes desired joint values from the target unless it is an
explicit inverse-kinematics baseline.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.control.constants import SAMPLE_TIME
from ocr.exceptions import DivergenceError, GainError
from ocr.kinematics.tasks.targets import OrientationTarget, PoseTarget, PositionTarget

if TYPE_CHECKING:
    from ocr.kinematics.tasks import Task
    from ocr.robots.model import RobotModel

__all__ = ["AnyTarget", "ControlSignals", "Controller", "Target", "check_finite",
           "check_gain_sizes", "check_posture", "saturate", "task_jacobian", "task_on_model",
           "torque_bounds"]


class Target(NamedTuple):
    """Desired Cartesian motion on the task axes at one instant."""

    x: np.ndarray
    """Desired position [m], of shape (m,)."""
    xd: np.ndarray
    """Desired velocity [m/s], of shape (m,)."""
    xdd: np.ndarray | None = None
    """Desired acceleration [m/s^2], of shape (m,), for baselines that use it."""


AnyTarget = Target | PositionTarget | OrientationTarget | PoseTarget
"""A target of any task type: a position task reads :class:`Target` (or the kinematics layer's
:class:`~ocr.kinematics.tasks.PositionTarget`), an orientation task an
:class:`~ocr.kinematics.tasks.OrientationTarget`, a pose task a
:class:`~ocr.kinematics.tasks.PoseTarget`."""


class ControlSignals(NamedTuple):
    """Internal signals of the last control step, for logging."""

    e: np.ndarray
    """Task error e [m, rad], of shape (m,) (a position task's ``x_d - x``)."""
    edot: np.ndarray
    """Its time derivative ė [m/s, rad/s], of shape (m,) (a position task's ``ẋ_d - J v``)."""
    force: np.ndarray
    """Cartesian force of the feedback law (F_PID) [N], of shape (m,)."""
    tau_task: np.ndarray
    """Feedback torque (``J^T F_PID`` for the PID) [N m], of shape (n,)."""
    tau_o: np.ndarray
    """Optimal part of the torque [N m], of shape (n,); zero for other controllers."""
    tau: np.ndarray
    """Applied torque after saturation [N m], of shape (n,)."""
    saturated: np.ndarray
    """Joints whose torque hit the bound, boolean of shape (n,)."""
    cost: float
    """Instantaneous cost ``I = 1/2 w^T K_o w`` (0 for controllers without one)."""


class Controller(abc.ABC):
    """Base of every controller.

    Attributes:
        sample_time: Control period T_s [s].
        n: Number of joints.
        m: Number of task axes.
    """

    sample_time: float
    n: int
    m: int
    name: str = "controller"
    """Default name of the controller's type; an instance may be given another."""
    _signals: ControlSignals | None = None

    def __init__(self, robot: RobotModel, sample_time: float = SAMPLE_TIME,
                 torque_limit: ArrayLike | None = None, model: pin.Model | None = None,
                 name: str | None = None, task: Task | None = None) -> None:
        """Validate the period, keep the task kinematics on the controller's own model
        (default ``robot.model``) and the per-joint torque bound.

        Args:
            robot: The arm and its task.
            sample_time: Control period T_s [s].
            torque_limit: Per-joint bound [N m] (scalar or (n,)); default the model's effort
                limits.
            model: The controller's own Pinocchio model (default ``robot.model``).
            name: Name in logs and tables (default the type's :attr:`name`).
            task: The task (:mod:`ocr.kinematics.tasks`); default the robot's position task.
                A task built on another model is rebuilt on the controller's.

        Raises:
            GainError: the period is not a positive number or the bound is invalid.
        """
        if not (sample_time > 0 and np.isfinite(sample_time)):
            raise GainError(f"sample_time must be a positive number of seconds, "
                            f"got {sample_time!r}")
        if name is not None:
            self.name = str(name)
        self.robot = robot
        self.sample_time = float(sample_time)
        self.model = robot.model if model is None else model
        self.task = task_on_model(task, robot, self.model)
        """The task: its error, Jacobian and second-order terms (a position task by default)."""
        self.n, self.m = robot.nv, self.task.m
        self.tau_max = torque_bounds(torque_limit, robot.effort_limit)

    def _saturate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque clipped to ±tau_max [N m] and the mask of saturated joints."""
        return saturate(tau, self.tau_max)

    @abc.abstractmethod
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Zero the internal states; some controllers use the initial state (q, v)."""

    @abc.abstractmethod
    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: AnyTarget) -> np.ndarray:
        """Torque [N m] of shape (n,) to hold over [t, t + sample_time), then advance.

        Args:
            t: Sample time [s].
            q: Measured configuration, of shape (nq,).
            v: Measured joint velocity [rad/s], of shape (n,).
            target: Desired task motion at t.
        """

    @property
    def signals(self) -> ControlSignals:
        """Signals of the last call to :meth:`step`."""
        if self._signals is None:
            raise RuntimeError("no control step yet")
        return self._signals


def check_gain_sizes(label: str, gains: Any, robot: RobotModel, task: Task | None = None
                     ) -> None:
    """Raise GainError unless ``gains`` (with ``m`` and ``n``) fit the task and the joints."""
    m, axes = (robot.m, robot.axes) if task is None else (task.m, " ".join(task.labels))
    if gains.m != m or gains.n != robot.nv:
        raise GainError(f"{label} gains are sized for m = {gains.m}, n = {gains.n}; the task "
                        f"has m = {m} ({axes}), the arm n = {robot.nv}")


def task_jacobian(task: Task, q: np.ndarray) -> np.ndarray:
    """The task Jacobian J = −∂e/∂q at q, of shape (m, n) (at rest, holding the value at q)."""
    return task.first_order(q, np.zeros(task.n), task.hold(q))[2]


def task_on_model(task: Task | None, robot: RobotModel, model: pin.Model, *,
                  fresh: bool = False) -> Task:
    """``task`` (default the robot's position task) evaluated on ``model``; ``fresh``: a new
    task with its own data even when ``task`` is already on ``model``.

    Raises:
        GainError: the task is on a model of another size.
    """
    from ocr.kinematics.tasks import PositionTask, make_task

    if task is None:
        return PositionTask(robot, model=model)
    if task.model is model and not fresh:
        return task
    if task.model.nv != model.nv or task.model.nq != model.nq:
        raise GainError(f"the task is on a model with nq = {task.model.nq}, nv = "
                        f"{task.model.nv}; the controller's has {model.nq}, {model.nv}")
    options = {} if task.kind == "position" else {"scale": task.scale}
    axes = "".join(task.labels) if task.kind == "position" else " ".join(task.labels)
    return make_task(task.kind, robot, axes, model=model, frame_id=task.frame_id, **options)


def check_posture(q_home: np.ndarray | None, robot: RobotModel, model: pin.Model
                  ) -> np.ndarray:
    """A posture of shape (nq,) for null-space terms: ``q_home`` or the robot's home.

    Raises:
        GainError: wrong size or non-finite entries.
    """
    home = robot.q_home if q_home is None else np.asarray(q_home, dtype=float)
    if home.shape != (model.nq,) or not np.all(np.isfinite(home)):
        raise GainError(f"q_home needs {model.nq} finite numbers, got shape {home.shape}")
    return home.copy()


def saturate(tau: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Torque clipped to ±bound [N m] and the mask of saturated joints, both of shape (n,)."""
    saturated = np.abs(tau) >= bound
    # np.clip(tau, -bound, bound), without its dispatch overhead (NaN propagates alike).
    return np.minimum(np.maximum(tau, -bound), bound), saturated


def torque_bounds(limit: ArrayLike | None, effort: np.ndarray) -> np.ndarray:
    """Per-joint torque bound [N m]: ``limit`` (scalar or (n,)) or else the model's effort limits.

    Raises:
        GainError: the bound has the wrong size or is not positive.
    """
    n = effort.shape[0]
    try:
        bound = np.array(effort if limit is None else
                         np.broadcast_to(np.asarray(limit, dtype=float), (n,)), dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"torque limit {limit!r} must be positive, one value or {n} values"
                        ) from None
    if bound.shape != (n,) or np.any(~(bound > 0)):
        raise GainError(f"torque limit {limit!r} must be positive, one value or {n} values")
    return bound


def check_finite(t: float, advice: str = "lower the gains or shorten the sample time",
                 **values: np.ndarray | float) -> None:
    """Raise :class:`DivergenceError` naming the time, the first non-finite quantity and what
    to try (``advice``: the controller's own knobs)."""
    for name, value in values.items():
        if not np.all(np.isfinite(value)):
            raise DivergenceError(
                f"{name} became non-finite at t = {t:.4f} s; the closed loop diverged: {advice}"
            )
