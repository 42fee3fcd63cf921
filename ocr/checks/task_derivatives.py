"""Every derivative a task provides (:mod:`ocr.kinematics.tasks`) against central differences.

In q along ``pinocchio.integrate`` (continuous joints included), in v, and in time along a motion
``q(t) = q ⊕ (t v + ½ t² q̈)`` against a moving target: ``J = −∂e/∂q``, ``N = −∂ė/∂q``,
``∂(Jᵀ F)/∂q``, ``∂ė/∂v = −J``, ``ė = de/dt`` and ``b = dė/dt + J q̈``. For ``ocr verify``
and the tests; never on a hot path.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from ocr.checks.finite_diff import fd_derivative
from ocr.checks.kinematics import Check, relative_error
from ocr.kinematics.tasks import (
    OrientationTarget,
    OrientationTask,
    PoseTarget,
    PositionTarget,
    PositionTask,
    Task,
)
from ocr.robots.model import RobotModel

__all__ = ["LABELS", "moving_target", "task_derivative_pairs", "verify_task"]

LABELS = {"J": "J = -de/dq", "N": "N = -d(edot)/dq", "dJtF_dq": "d(J^T F)/dq",
          "dedot_dv": "d(edot)/dv = -J", "edot": "edot = de/dt", "bias": "b = d(edot)/dt + J qdd"}
"""Row labels of :func:`verify_task`, by key of :func:`task_derivative_pairs`."""


def moving_target(task: Task, q0: np.ndarray, rng: np.random.Generator
                  ) -> Callable[[float], Any]:
    """A target function ``t -> target`` of the task's type near its value at q0, exact rates.

    Position ``x₀ + t u + ½ t² a``; rotation ``exp(φ(t)) R_t R₀`` with ``φ = t w + ½ t² α``
    (a turning axis), whose world angular velocity is ``J_l(φ) φ̇ = Jexp3(φ)ᵀ φ̇``. The angular
    acceleration is exact at t = 0 only (α there), where the bias is checked.
    """
    held = task.hold(q0)
    u, a = rng.standard_normal(3) * 0.1, rng.standard_normal(3) * 0.2
    w, alpha = rng.standard_normal(3) * 0.5, rng.standard_normal(3)
    if isinstance(task, PositionTask):
        m = task.m
        x0 = held.x + 0.02 * rng.standard_normal(m)
        u, a = u[:m], a[:m]
        return lambda t: PositionTarget(x0 + t * u + 0.5 * t * t * a, u + t * a, a)
    start = pin.exp3(rng.standard_normal(3) * 0.3) @ held.rotation

    def rotation(t: float) -> tuple[np.ndarray, np.ndarray]:
        phi = t * w + 0.5 * t * t * alpha
        return pin.exp3(phi) @ start, pin.Jexp3(phi).T @ (w + t * alpha)

    if isinstance(task, OrientationTask):
        return lambda t: OrientationTarget(*rotation(t), alpha)
    x0 = held.x + 0.02 * rng.standard_normal(3)

    def pose(t: float) -> PoseTarget:
        rot, omega = rotation(t)
        return PoseTarget(x0 + t * u + 0.5 * t * t * a, u + t * a, a, rot, omega, alpha)

    return pose


def task_derivative_pairs(task: Task, q: np.ndarray, v: np.ndarray, qdd: np.ndarray,
                          target_at: Callable[[float], Any], force: np.ndarray, h: float = 1e-6
                          ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{key: (analytic, central-difference reference)}`` at t = 0 (keys as :data:`LABELS`).

    Args:
        task: The task.
        q, v, qdd: State (nq,), (n,) and the joint acceleration of the motion (n,).
        target_at: Target as a function of time [s] (exact rates, e.g. :func:`moving_target`).
        force: Task force F (m,) of the ∂(Jᵀ F)/∂q check.
        h: Difference step [rad, rad/s, s].
    """
    model = task.model
    target = target_at(0.0)
    state = task.evaluate(q, v, target)

    def along(t: float):
        qt = pin.integrate(model, q, t * v + 0.5 * t * t * qdd)
        return task.evaluate(qt, v + t * qdd, target_at(t))

    def at(qq: np.ndarray):
        return task.evaluate(qq, v, target)

    fd_v = np.stack([(task.evaluate(q, v + h * d, target).edot
                      - task.evaluate(q, v - h * d, target).edot) / (2 * h)
                     for d in np.eye(task.n)], axis=-1)
    plus, minus = along(h), along(-h)
    return {
        "J": (state.J, -fd_derivative(model, q, lambda qq: at(qq).e, h)),
        "N": (state.N, -fd_derivative(model, q, lambda qq: at(qq).edot, h)),
        "dJtF_dq": (state.dJtF_dq(force),
                    fd_derivative(model, q, lambda qq: at(qq).J.T @ force, h)),
        "dedot_dv": (-state.J, fd_v),
        "edot": (state.edot, (plus.e - minus.e) / (2 * h)),
        "bias": (state.bias, (plus.edot - minus.edot) / (2 * h) + state.J @ qdd),
    }


def verify_task(task: Task, robot: RobotModel, samples: int = 3, seed: int = 0,
                tolerance: float = 1e-6) -> list[Check]:
    """The worst discrepancy of each row of :func:`task_derivative_pairs` over random states
    (q near home, v, q̈ and F standard normal, a :func:`moving_target`)."""
    rng = np.random.default_rng(seed)
    worst: dict[str, tuple[float, float]] = {}
    for _ in range(samples):
        q = robot.random_configuration(rng)
        v, qdd = rng.standard_normal(robot.nv), rng.standard_normal(robot.nv)
        pairs = task_derivative_pairs(task, q, v, qdd, moving_target(task, q, rng),
                                      rng.standard_normal(task.m))
        for key, (value, ref) in pairs.items():
            err = relative_error(value, ref)
            old = worst.get(key, (0.0, 0.0))
            worst[key] = (max(old[0], err[0]), max(old[1], err[1]))
    return [Check(f"{task.kind}: {LABELS[k]}", a, r, tolerance) for k, (a, r) in worst.items()]
