"""Cartesian PID mapped to joint torques through Jᵀ, (5)-(8): the paper's stabilising part."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.backend import requested, resolve
from ocr.control.base import AnyTarget, Controller, ControlSignals, check_finite
from ocr.control.constants import SAMPLE_TIME
from ocr.control.gains import PIDGains, as_vector, gain_times
from ocr.exceptions import BackendError, GainError
from ocr.kinematics.tasks import Task
from ocr.numerics import all_finite
from ocr.robots.model import RobotModel

__all__ = ["CartesianPID", "advance_integral", "check_pid_size", "pid_force"]


class CartesianPID(Controller):
    """τ = sat(Jᵀ F_PID), F_PID = K_p e + K_d ė + K_i z, ż = e (forward Euler per sample).

    Args:
        robot: The arm.
        gains: Cartesian PID gains for the task's m axes (N/m on linear axes, N m/rad on
            rotational ones).
        sample_time: Control period T_s [s].
        torque_limit: Per-joint bound [N m] (scalar or (n,)); default the model's effort limits.
        model: The controller's own Pinocchio model (default ``robot.model``), which may differ
            from the simulated plant's.
        gravity_compensation: Add the model's g(q) to the torque (a baseline, not the paper's);
            the default name is then ``"pid+g"``.
        joint_damping: Joint viscous damping ``-B q̇`` added to the feedback [N m s/rad],
            scalar or (n,), default 0 as in the paper. On arms with more joints than task axes
            the Cartesian PID leaves the null space undamped; a little damping keeps the
            self-motion bounded without any joint reference.
        name: Name in logs and tables (default ``"pid"``, or ``"pid+g"`` with gravity
            compensation).
        task: The task (default the robot's position task); e, ė and J come from it.
        backend: ``"auto"`` (the compiled period inside a whole compiled run,
            :mod:`ocr.sim.compiled_run`, when the extension is available and supports the
            configuration, :mod:`ocr.control.compiled_pid`), ``"python"`` or ``"compiled"`` (a
            :class:`~ocr.exceptions.BackendError` when it is unavailable or the configuration
            is not compiled); ``OCR_BACKEND`` in the environment overrides it. :meth:`step`
            itself is always Python.

    Attributes:
        backend: The backend of the PID's period in a whole run, ``"compiled"`` or
            ``"python"``.
        backend_note: Why ``"auto"`` runs the Python period although the extension is there,
            or empty.
    """

    name = "pid"

    def __init__(self, robot: RobotModel, gains: PIDGains, sample_time: float = SAMPLE_TIME,
                 torque_limit: ArrayLike | None = None, model: pin.Model | None = None,
                 gravity_compensation: bool = False, joint_damping: float | np.ndarray = 0.0,
                 name: str | None = None, task: Task | None = None,
                 backend: str = "auto") -> None:
        if name is None and gravity_compensation:
            name = "pid+g"
        super().__init__(robot, sample_time, torque_limit, model, name, task)
        check_pid_size(gains, self.task)
        self.gains = gains
        self.gravity_compensation = gravity_compensation
        self.joint_damping = as_vector(joint_damping, robot.nv, "joint_damping",
                                       sign="nonnegative")
        self._damped = bool(np.any(self.joint_damping))
        self._zero = np.zeros(self.n)
        self.z = np.zeros(self.m)
        self._backend_arg = backend
        self.backend, self.backend_note = resolve(backend), ""
        if self.backend == "compiled":
            from ocr.control.compiled_pid import unsupported

            why = unsupported(self)
            if why is not None:
                if requested(backend) == "compiled":
                    raise BackendError(f"the compiled PID period does not support {why}; use "
                                       "backend 'auto' or 'python'")
                self.backend, self.backend_note = "python", f"{why} not compiled: Python period"

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        self.z = np.zeros(self.m)
        self._signals = None

    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: AnyTarget) -> np.ndarray:
        e, edot, J = self.task.first_order(q, v, target)  # the PID needs no Hessian
        force = pid_force(self.gains, e, edot, self.z)
        tau_task = J.T.dot(force)
        if self._damped:
            tau_task = tau_task - self.joint_damping * v
        if self.gravity_compensation:
            tau_task = tau_task + pin.computeGeneralizedGravity(self.model, self.task.data, q)
        tau, saturated = self._saturate(tau_task)
        if not all_finite(tau):
            check_finite(t, tau=tau)
        self._signals = ControlSignals(e, edot, force, tau_task, self._zero, tau,
                                       saturated, 0.0)
        self.z = advance_integral(self.z, e, self.sample_time, self.gains.integral_limit)[0]
        return tau


def check_pid_size(gains: PIDGains, task: Task) -> None:
    """Raise GainError unless the PID gains have one entry per task axis."""
    if gains.m != task.m:
        raise GainError(f"PID gains are for {gains.m} axes but the task has {task.m} "
                        f"({' '.join(task.labels)})")


def pid_force(gains: PIDGains, e: np.ndarray, edot: np.ndarray, z: np.ndarray) -> np.ndarray:
    """F_PID = K_p e + K_d ė + K_i z [N], of shape (m,) (diagonal or full gains)."""
    if not gains.full:
        return gains.kp * e + gains.kd * edot + gains.ki * z
    return gain_times(gains.kp, e) + gain_times(gains.kd, edot) + gain_times(gains.ki, z)


def advance_integral(z: np.ndarray, e: np.ndarray, sample_time: float,
                     limit: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """z ← z + T_s e (forward Euler), clamped to ±limit when anti-windup is on.

    Returns:
        The new z [m s] (m,), and the mask of axes left free by the clamp, or None when there
        is no clamp (every axis free).
    """
    z = z + sample_time * e
    if limit is None:
        return z, None
    free = np.abs(z) < limit
    return np.clip(z, -limit, limit), free
