"""Can the arm follow a desired path inside its joint limits? An offline check by bounded IK.

:func:`~ocr.sim.reach.check_reachable` compares a path with the estimated workspace; a path
inside the workspace may still need a joint past its limit (the workspace of a bounded arm is
not convex in joint space). :func:`check_feasible` follows the path with a damped
least-squares inverse kinematics on the task axes, the joints clamped inside their limits: at
each sample, from the previous sample's solution (the first from the start posture q0), a few
damped Newton steps on the task-position error, each integrated on the configuration manifold
(``pinocchio.integrate``: continuous joints stay free, nq ≠ nv works) and clamped to
``[lower + margin, upper − margin]`` with ``margin`` a fraction of the joint's range; a joint at
its bound that the step pushes outward is taken out of the next solve (active set), so the
other joints make up for it. The controllers use no IK; this is a check before a run.

An orientation or pose task (``task=``) is followed the same way on the task's own error and
Jacobian (``e``, ``J = −∂e/∂q`` from :meth:`~ocr.kinematics.tasks.Task.first_order`: a damped
least-squares step on any task), each row weighed by :attr:`~ocr.kinematics.tasks.Task.weights`
so that the miss is in metres (a rotation of θ rad counts as ``scale·θ``, 0.1 m per rad by
default: 1 mm of tolerance is 10 mrad).

The thresholds of the defaults fitted to an arm (this check, the singular start of
:mod:`ocr.sim.posture`) are the constants below, stated once.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, NamedTuple, cast

import numpy as np
import pinocchio as pin

from ocr.control.base import AnyTarget, Target
from ocr.control.constants import LIMIT_BAND
from ocr.control.nullspace import bounded_joints
from ocr.exceptions import TrajectoryError
from ocr.kinematics.tasks import Task
from ocr.robots.model import RobotModel
from ocr.sim.route import Route, posture_step

__all__ = ["AT_LIMIT", "LIMIT_MARGIN", "MISS_TOLERANCE", "SINGULAR_RATIO", "FeasibilityWarning",
           "PathFeasibility", "check_feasible", "ensure_feasible"]

MISS_TOLERANCE = 1e-3
"""Largest miss [m] of the bounded IK for a path to count as feasible."""
LIMIT_MARGIN = LIMIT_BAND
"""Share of each joint's range that a default path keeps clear of either limit: the limit
barrier's band (:data:`~ocr.control.constants.LIMIT_BAND`), so that the fitted path can be
followed without a joint in the band where the barrier pushes against the task (issue 18; it
was 0.05 before, and the paths that needed a joint in the band lost to the PID)."""
AT_LIMIT = 0.005
"""A feasible path whose IK comes closer to a joint limit than this share of the range warns."""
SINGULAR_RATIO = 0.05
"""A start posture is singular when the smallest singular value of the task-position Jacobian
divided by the arm's reach is below this (see :mod:`ocr.sim.posture`)."""

_SAMPLES = 200
_STEPS = 6          # damped Newton steps per sample (40 at the first)
_MAX_STEP = 0.3     # [rad or m] largest joint change per Newton step
_CENTRING = 0.05   # share of the way to mid-range per sample, in the task's null space
_DAMPING = 1e-3     # damping λ relative to the arm's reach (λ² added to J Jᵀ, [m²])


class FeasibilityWarning(UserWarning):
    """A desired path cannot be followed inside the joint limits (bounded IK)."""


class PathFeasibility(NamedTuple):
    """What a bounded IK along a path found (:func:`check_feasible`)."""

    miss: float
    """Worst distance between the path and the IK's frame position [m]."""
    time: float
    """Time of the worst miss [s]."""
    target: np.ndarray
    """Desired position at that time [m], of shape (m,)."""
    joint: str | None
    """Joint at its clamp at the worst miss (the farthest past it, had it been free), else
    None (the miss is then one of reach or of a singularity, not of a limit)."""
    side: str
    """``"lower"`` or ``"upper"``: which bound of ``joint`` (empty when joint is None)."""
    overshoot: float
    """How far past its clamp ``joint`` would go to follow the path at ``time`` [rad or m]
    (IK with that joint released; 0 when joint is None)."""
    margin: float
    """Smallest distance of any bounded joint to its limits along the IK path, as a share of
    its range (inf when no joint is bounded)."""
    margin_joint: str | None
    """The joint of ``margin`` (None when no joint is bounded)."""
    margin_time: float
    """When ``margin`` is reached [s]."""
    times: np.ndarray
    """Sample times [s], of shape (K,)."""
    errors: np.ndarray
    """Miss at each sample [m], of shape (K,)."""
    q: np.ndarray
    """IK configurations, of shape (K, nq)."""

    @property
    def feasible(self) -> bool:
        """Whether the miss is at most :data:`MISS_TOLERANCE`."""
        return self.miss <= MISS_TOLERANCE

    def describe(self, unit: str = "rad") -> str:
        """One line: the miss, when, and which joint at which bound (or what else)."""
        where = f"misses the path by {1e3 * self.miss:.1f} mm at t = {self.time:.2f} s"
        if self.joint is None:
            return f"{where} with no joint at its limit (out of reach or singular)"
        return (f"{where}: {self.joint} is at its {self.side} limit and would need "
                f"{self.overshoot:.3g} {unit} more")


class _Solver:
    """Bounded damped least-squares IK on the task axes of a robot (or on a task's error)."""

    def __init__(self, robot: RobotModel, margin: float, reach: float,
                 task: Task | None = None, route: Route | None = None) -> None:
        self.model, self.data = robot.model, robot.model.createData()
        self.route = route
        self.fid, self.rows = robot.frame_id, robot.axis_index
        iq, iv, lo, hi = bounded_joints(self.model)
        span = hi - lo
        self.iq, self.iv, self.lo, self.hi, self.span = iq, iv, lo, hi, span
        self.clo, self.chi = lo + margin * span, hi - margin * span
        self.mid = 0.5 * (lo + hi)
        self.task = task
        m = len(self.rows) if task is None else task.m
        self.lam2 = (_DAMPING * reach) ** 2 * np.eye(m)
        if task is not None:
            self.weights, self.zero_v = task.weights, np.zeros(self.model.nv)

    def error(self, q: np.ndarray, target: np.ndarray | Any) -> tuple[np.ndarray, np.ndarray]:
        """Task error [m] (m,) and task Jacobian [m/rad] (m, nv) at q (a task's: both weighed
        into metres)."""
        if self.task is not None:
            e, _, jac = self.task.first_order(q, self.zero_v, target)
            w = self.weights
            return w * e, w[:, None] * jac
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.fid,
                                       pin.LOCAL_WORLD_ALIGNED)
        jac = np.reshape(jac, (6, self.model.nv))[:3][self.rows]
        x = self.data.oMf[self.fid].translation[self.rows]
        return target - x, jac

    def clamp(self, q: np.ndarray, free: np.ndarray) -> np.ndarray:
        q = q.copy()
        q[self.iq] = np.where(free, q[self.iq], np.clip(q[self.iq], self.clo, self.chi))
        return q

    def solve(self, q: np.ndarray, target: Any, steps: int,
              free: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """A few bounded damped Newton steps towards target; (q, miss [m])."""
        free = np.zeros(len(self.iq), dtype=bool) if free is None else free
        e, jac = self.error(q, target)
        miss = float(np.linalg.norm(e))
        for step in range(steps):
            if miss < 0.05 * MISS_TOLERANCE and step > 0:
                break
            active = np.ones(self.model.nv, dtype=bool)
            z = np.zeros(self.model.nv)  # null-space step towards the middle of the ranges,
            if step == 0 and self.route is not None:  # or along a controller's route
                z = _CENTRING * posture_step(self.model, self.route, q, self.iq, self.iv,
                                             self.lo, self.hi)
                z[self.iv] *= ~free
            elif step == 0:  # once per sample: the later steps correct only the task error
                z[self.iv] = _CENTRING * (self.mid - q[self.iq]) * ~free
            for _ in range(2):  # drop the joints at a bound that the step pushes outward
                ja = jac * active
                pinv = ja.T @ np.linalg.inv(ja @ ja.T + self.lam2)
                dq = pinv @ e + (z - pinv @ (ja @ z)) * active  # task, then centring
                qi, d = q[self.iq], dq[self.iv]
                pushed = ~free & (((qi <= self.clo + 1e-12) & (d < 0))
                                  | ((qi >= self.chi - 1e-12) & (d > 0)))
                if not pushed.any() or not active[self.iv[pushed]].any():
                    break
                active[self.iv[pushed]] = False
            dq *= min(1.0, _MAX_STEP / max(np.max(np.abs(dq)), 1e-300))
            q = self.clamp(pin.integrate(self.model, q, dq), free)
            e, jac = self.error(q, target)
            last, miss = miss, float(np.linalg.norm(e))
            if step > 0 and miss > 0.99 * last and miss > MISS_TOLERANCE:  # stalled at a bound
                break
        return q, miss

    def at_bound(self, q: np.ndarray) -> np.ndarray:
        """-1 / +1 for bounded joints at their lower / upper clamp, else 0, of shape (nb,)."""
        qi, tol = q[self.iq], 1e-9 * np.maximum(self.span, 1.0)
        return np.where(qi <= self.clo + tol, -1, np.where(qi >= self.chi - tol, 1, 0))


def check_feasible(robot: RobotModel, trajectory: Callable[[float], AnyTarget], duration: float,
                   q0: np.ndarray, *, margin: float = 0.0, samples: int = _SAMPLES,
                   stop_above: float | None = None, task: Task | None = None,
                   route: Route | None = None) -> PathFeasibility:
    """Follow a path with a bounded IK from q0 and report its worst miss and tightest joint.

    Args:
        robot: The arm and its task.
        trajectory: Desired task motion, ``t [s] -> Target`` with x of shape (m,).
        duration: Length of the run [s].
        q0: Start posture, of shape (nq,) (clamped into the bounds first).
        margin: Share of each joint's range kept clear of either limit by the IK, in [0, 0.5)
            (0: the limits themselves; :data:`LIMIT_MARGIN` for the defaults).
        samples: Number of path samples, evenly spaced over [0, duration].
        stop_above: Stop at the first sample missed by more than this [m] (a quick "no"); the
            result then covers the samples up to it (None: the whole path).
        task: An orientation or pose task whose targets the trajectory gives: the IK follows
            its weighed error (see the module docstring); ``target`` of the result is then the
            target's position (3,), or empty for an orientation task.
        route: Resolve the self-motion as a controller holding this rest posture does
            (:mod:`ocr.sim.route`) instead of drifting towards the middle of each range: the
            IK then predicts that controller's route.

    Returns:
        A :class:`PathFeasibility`.

    Raises:
        TrajectoryError: bad duration, margin, or a target of the wrong shape or not finite.
    """
    from ocr.sim.reach import estimate_workspace

    if not (np.isfinite(duration) and duration >= 0):
        raise TrajectoryError(f"run duration must be a finite number of seconds >= 0, "
                              f"got {duration!r}")
    if not 0.0 <= margin < 0.5:
        raise TrajectoryError(f"joint-limit margin must be in [0, 0.5), got {margin!r}")
    if route is not None and (np.shape(route.rest) != (robot.nq,)
                              or np.shape(route.weights) != (robot.nv,)):
        raise TrajectoryError(f"the route's rest posture and weights must have {robot.nq} and "
                              f"{robot.nv} values for {robot.name}, got "
                              f"{np.size(route.rest)} and {np.size(route.weights)}; build it "
                              "with ocr.experiments.presets.posture_route(robot, q0)")
    solver = _Solver(robot, margin, estimate_workspace(robot).r_max, task, route)
    times = np.linspace(0.0, float(duration), max(int(samples), 2))
    targets: Any  # the task's targets, or a position task's positions of shape (K, m)
    if task is not None:
        targets = [trajectory(float(t)) for t in times]
    else:
        targets = np.array([np.asarray(cast(Target, trajectory(float(t))).x, dtype=float)
                            for t in times])
    if task is None and (targets.shape[1:] != (robot.m,) or not np.all(np.isfinite(targets))):
        raise TrajectoryError(f"the trajectory must give {robot.m} finite task positions "
                              f"({robot.axes}) at every time")
    q = np.asarray(q0, dtype=float)
    inside = (q[solver.iq] >= solver.lo) & (q[solver.iq] <= solver.hi)
    # A start closer to a limit than the margin is allowed; the joint gets no closer.
    solver.clo = np.where(inside, np.minimum(solver.clo, q[solver.iq]), solver.clo)
    solver.chi = np.where(inside, np.maximum(solver.chi, q[solver.iq]), solver.chi)
    q = solver.clamp(q, np.zeros(len(solver.iq), dtype=bool))
    qs, errors = np.zeros((len(times), robot.nq)), np.zeros(len(times))
    for k, target in enumerate(targets):
        q, errors[k] = solver.solve(q, target, 40 if k == 0 else _STEPS)
        qs[k] = q
        if stop_above is not None and errors[k] > stop_above:
            times, targets, errors, qs = times[:k + 1], targets[:k + 1], errors[:k + 1], qs[:k + 1]
            break
    worst = int(np.argmax(errors))
    joint, side, overshoot = None, "", 0.0
    if errors[worst] > MISS_TOLERANCE and len(solver.iq):
        bound = solver.at_bound(qs[worst])
        if bound.any():
            released, _ = solver.solve(qs[worst], targets[worst], 20, free=bound != 0)
            past = np.where(bound < 0, solver.clo - released[solver.iq],
                            released[solver.iq] - solver.chi) * (bound != 0)
            j = int(np.argmax(past))
            joint = robot.model.names[int(solver.iv[j]) + 1]
            side = "lower" if bound[j] < 0 else "upper"
            overshoot = float(max(past[j], 0.0))
    margin_left, margin_joint, margin_time = np.inf, None, 0.0
    if len(solver.iq):
        qi = qs[:, solver.iq]
        share = np.minimum(qi - solver.lo, solver.hi - qi) / solver.span  # (K, nb)
        k_min, j_min = (int(i) for i in np.unravel_index(np.argmin(share), share.shape))
        margin_left, margin_time = float(share[k_min, j_min]), float(times[k_min])
        margin_joint = robot.model.names[int(solver.iv[j_min]) + 1]
    shown = (targets[worst].copy() if task is None
             else np.asarray(getattr(targets[worst], "x", np.zeros(0)), dtype=float).copy())
    return PathFeasibility(float(errors[worst]), float(times[worst]), shown,
                           joint, side, overshoot, margin_left, margin_joint, margin_time,
                           times, errors, qs)


def joint_unit(robot: RobotModel, name: str | None) -> str:
    """``"m"`` for a prismatic joint, else ``"rad"``."""
    if name is None or name not in robot.model.names:
        return "rad"
    kind = robot.model.joints[robot.model.getJointId(name)].shortname()
    return "m" if kind.startswith("JointModelP") else "rad"


def ensure_feasible(robot: RobotModel, trajectory: Callable[[float], AnyTarget], duration: float,
                    q0: np.ndarray, strict: bool = False, task: Task | None = None
                    ) -> PathFeasibility:
    """Warn (:class:`FeasibilityWarning`) when the path cannot be followed inside the joint
    limits, or raise if strict; a feasible path that needs a joint within :data:`AT_LIMIT` of
    its range from a limit also warns (never raises).

    The path is first followed with :data:`LIMIT_MARGIN` (the route a fitted default path
    has), then, if that fails, with the limits themselves.

    Returns:
        The :class:`PathFeasibility` of the last :func:`check_feasible`.

    Raises:
        TrajectoryError: strict and the path is not feasible.
    """
    found = check_feasible(robot, trajectory, duration, q0, margin=LIMIT_MARGIN, task=task)
    if found.feasible:  # a route with the defaults' margin: nothing to say
        return found
    found = check_feasible(robot, trajectory, duration, q0, task=task)
    if found.feasible:
        if found.margin < AT_LIMIT:
            warnings.warn(f"the path can be followed inside the joint limits only with "
                          f"{found.margin_joint} {found.margin:.1%} of its range from a limit "
                          f"at t = {found.margin_time:.2f} s (bounded IK); the controllers may "
                          "cross it: shrink or move the path, or start elsewhere (q0)",
                          FeasibilityWarning, stacklevel=2)
        return found
    text = (f"the path cannot be followed inside the joint limits: a bounded IK "
            f"{found.describe(joint_unit(robot, found.joint))}")
    if strict:
        raise TrajectoryError(f"{text}; shrink or move the path, or start elsewhere (q0), or "
                              "drop --strict")
    warnings.warn(f"{text} (the run goes on; --strict refuses it)", FeasibilityWarning,
                  stacklevel=2)
    return found
