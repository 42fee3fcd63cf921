"""Is a desired trajectory inside the arm's workspace? A check before a run, without inverse
kinematics.

The workspace on the task axes is estimated from random configurations inside the joint limits
(continuous joints take any angle): the task-axis distance ``r`` of the frame from the origin
of the first moving joint, its range ``[r_min, r_max]``, and the bounding box of the frame on
each task axis. The extremes of the sample are then sharpened by a few projected gradient steps
on the joint coordinates (the sampled extremes of a 7-dof arm fall short of the true ones). The
estimate is cached per robot. Targets farther than ``r_max``, closer than ``r_min``, or outside
the box by more than a margin (5 mm or 2 % of the reach, the larger) are reported.
"""

from __future__ import annotations

import warnings
import weakref
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.control.base import Target
from ocr.exceptions import TrajectoryError
from ocr.robots.model import RobotModel

__all__ = ["ReachabilityWarning", "Workspace", "check_reachable", "ensure_reachable",
           "estimate_workspace"]

_PRISMATIC_RANGE = 1.0  # [m], stands in for a prismatic joint without finite limits
_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class ReachabilityWarning(UserWarning):
    """A desired trajectory leaves the estimated workspace of the arm."""


class Workspace(NamedTuple):
    """Estimated workspace of the frame on the task axes."""

    origin: np.ndarray
    """Origin of the first moving joint on the task axes [m], of shape (m,)."""
    r_min: float
    """Smallest task-axis distance of the frame from ``origin`` [m]."""
    r_max: float
    """Largest task-axis distance of the frame from ``origin`` (the reach) [m]."""
    lower: np.ndarray
    """Lowest frame position on each task axis [m], of shape (m,)."""
    upper: np.ndarray
    """Highest frame position on each task axis [m], of shape (m,)."""
    margin: float
    """Tolerance of the checks [m]: ``max(5 mm, 2 % of r_max)``."""


def _tangent_bounds(model: pin.Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampling range of each tangent coordinate and which ones are bounded, each (nv,)."""
    lo, hi = np.full(model.nv, -np.pi), np.full(model.nv, np.pi)
    bounded = np.zeros(model.nv, dtype=bool)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        iv, iq = joint.idx_v, joint.idx_q
        if joint.nq != 1:  # continuous joint stored as (cos, sin): any angle
            continue
        low, up = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        if joint.shortname().startswith("JointModelP"):
            lo[iv] = max(low, -_PRISMATIC_RANGE) if np.isfinite(low) else -_PRISMATIC_RANGE
            hi[iv] = min(up, _PRISMATIC_RANGE) if np.isfinite(up) else _PRISMATIC_RANGE
            bounded[iv] = True
        elif np.isfinite(low) and np.isfinite(up) and up - low < 2 * np.pi:
            lo[iv], hi[iv], bounded[iv] = low, up, True
    return lo, hi, bounded


class _Probe:
    """Frame position and Jacobian on the task axes as functions of tangent coordinates u."""

    def __init__(self, robot: RobotModel) -> None:
        self.model, self.data = robot.model, robot.model.createData()
        self.fid, self.axes = robot.frame_id, robot.axis_index
        self.q0 = pin.neutral(self.model)

    def position(self, u: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, pin.integrate(self.model, self.q0, u))
        return self.data.oMf[self.fid].translation[self.axes].copy()

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        q = pin.integrate(self.model, self.q0, u)
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.fid,
                                       pin.LOCAL_WORLD_ALIGNED)
        return jac[:3][self.axes]


def _climb(probe: _Probe, objective: Callable[[np.ndarray], float],
           direction: Callable[[np.ndarray], np.ndarray], u: np.ndarray,
           bounds: tuple[np.ndarray, np.ndarray, np.ndarray], iters: int = 30) -> float:
    """Largest objective(p) found by normalised gradient steps with step halving from u."""
    lo, hi, bounded = bounds
    p = probe.position(u)
    best, step = objective(p), 0.2
    for _ in range(iters):
        grad = probe.jacobian(u).T @ direction(p)
        norm = np.linalg.norm(grad)
        if norm < 1e-12:
            break
        while step > 1e-3:
            trial = u + step * grad / norm
            trial = np.where(bounded, np.clip(trial, lo, hi), trial)
            p_trial = probe.position(trial)
            value = objective(p_trial)
            if value > best:
                u, p, best = trial, p_trial, value
                step *= 1.5
                break
            step *= 0.5
        else:
            break
    return best


def estimate_workspace(robot: RobotModel, samples: int = 400, seed: int = 0) -> Workspace:
    """Workspace of the robot's frame on its task axes, cached per (robot, samples, seed).

    Args:
        robot: The arm and its task.
        samples: Number of random configurations (the home configuration is added).
        seed: Seed of the configurations.
    """
    key = (int(samples), int(seed))
    per_robot = _CACHE.setdefault(robot, {})
    if key in per_robot:
        return per_robot[key]
    model, probe = robot.model, _Probe(robot)
    bounds = _tangent_bounds(model)
    rng = np.random.default_rng(seed)
    us = rng.uniform(bounds[0], bounds[1], (max(int(samples), 1), model.nv))
    us = np.vstack([us, pin.difference(model, probe.q0, robot.q_home)])
    points = np.array([probe.position(u) for u in us])  # (K, m)
    first = model.supports[model.frames[robot.frame_id].parentJoint][1]
    origin = model.jointPlacements[first].translation[robot.axis_index].copy()
    rel = points - origin
    dist = np.linalg.norm(rel, axis=1)

    def unit(sign: float):
        return lambda p: sign * (p - origin) / max(np.linalg.norm(p - origin), 1e-12)

    def climb(score: np.ndarray, objective, direction) -> float:
        starts = np.argsort(-score)[:3]
        return max(_climb(probe, objective, direction, us[i], bounds) for i in starts)

    r_max = climb(dist, lambda p: np.linalg.norm(p - origin), unit(1.0))
    r_min = -climb(-dist, lambda p: -np.linalg.norm(p - origin), unit(-1.0))
    lower, upper = np.zeros(robot.m), np.zeros(robot.m)
    for i in range(robot.m):
        e = np.eye(robot.m)[i]
        upper[i] = climb(points[:, i], lambda p, i=i: p[i], lambda p, e=e: e)
        lower[i] = -climb(-points[:, i], lambda p, i=i: -p[i], lambda p, e=e: -e)
    space = Workspace(origin, float(max(r_min, 0.0)), float(r_max), lower, upper,
                      max(0.005, 0.02 * float(r_max)))
    per_robot[key] = space
    return space


def _point(axes: str, x: np.ndarray) -> str:
    return "(" + ", ".join(f"{a} = {v:.3f}" for a, v in zip(axes, x, strict=True)) + ") m"


def check_reachable(robot: RobotModel, trajectory: Callable[[float], Target], duration: float,
                    samples: int = 400, seed: int = 0) -> list[str]:
    """Problems of a desired trajectory against the estimated workspace; empty when fine.

    Args:
        robot: The arm and its task.
        trajectory: Desired task motion, ``t [s] -> Target`` with x of shape (m,).
        duration: Length of the run [s]; the trajectory is checked every 10 ms (at most 5001
            and at least 201 times).
        samples: Random configurations of the workspace estimate.
        seed: Their seed.

    Returns:
        One line per kind of problem, naming the first offending time and point.

    Raises:
        TrajectoryError: the trajectory has the wrong number of axes, or the duration is bad.
    """
    if not (np.isfinite(duration) and duration >= 0):
        raise TrajectoryError(f"run duration must be a finite number of seconds >= 0, "
                              f"got {duration!r}")
    times = np.linspace(0.0, float(duration), min(5001, max(201, int(duration / 0.01) + 1)))
    xs = [np.asarray(trajectory(float(t)).x, dtype=float) for t in times]
    if any(x.shape != (robot.m,) for x in xs):
        bad = next(x.shape for x in xs if x.shape != (robot.m,))
        raise TrajectoryError(f"the trajectory gives positions of shape {bad} but the task of "
                              f"{robot.name} has {robot.m} axes ({robot.axes}); match them")
    x = np.array(xs)
    problems: list[str] = []
    finite = np.all(np.isfinite(x), axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        problems.append(f"the target is not finite at t = {times[k]:.3f} s")
    x = np.where(finite[:, None], x, 0.0)
    ws = estimate_workspace(robot, samples, seed)
    dist = np.linalg.norm(x - ws.origin, axis=1)
    joint = robot.joint_names[0] if robot.joint_names else "the base"

    def report(mask: np.ndarray, text: str) -> None:
        mask = mask & finite
        if mask.any():
            k = int(np.argmax(mask))
            problems.append(f"target {_point(robot.axes, x[k])} at t = {times[k]:.3f} s "
                            + text.format(d=dist[k], v=x[k]) + f" ({100 * mask.mean():.0f} % "
                            "of the run)")

    report(dist > ws.r_max + ws.margin, f"is {{d:.3f}} m from {joint}, beyond the arm's reach "
           f"of about {ws.r_max:.3f} m")
    if ws.r_min > ws.margin:
        report(dist < ws.r_min - ws.margin, f"is {{d:.3f}} m from {joint}, inside the arm's "
               f"inner limit of about {ws.r_min:.3f} m")
    for i, axis in enumerate(robot.axes):
        outside = (x[:, i] > ws.upper[i] + ws.margin) | (x[:, i] < ws.lower[i] - ws.margin)
        report(outside, f"is outside the workspace's {axis} range "
               f"[{ws.lower[i]:.3f}, {ws.upper[i]:.3f}] m")
    return problems


def ensure_reachable(robot: RobotModel, trajectory: Callable[[float], Target], duration: float,
                     strict: bool = False) -> list[str]:
    """Warn (:class:`ReachabilityWarning`) about each problem, or raise the first if strict.

    Returns:
        The problems found by :func:`check_reachable`.

    Raises:
        TrajectoryError: strict and the trajectory leaves the workspace.
    """
    problems = check_reachable(robot, trajectory, duration)
    if problems and strict:
        raise TrajectoryError(f"{problems[0]}; choose a target inside the workspace or drop "
                              "--strict")
    for problem in problems:
        warnings.warn(problem, ReachabilityWarning, stacklevel=2)
    return problems
