"""Is a start posture at or near a singularity of the task? And a well-conditioned one near it.

The measure is ``s = σ_min(J) / r_max``: the smallest singular value of the task-position
Jacobian J [m/rad] (m, n), divided by the arm's estimated reach r_max [m]
(:func:`ocr.sim.reach.estimate_workspace`), so that it does not depend on the arm's size. At
the bundled arms' homes s is 0.23-0.32 (talos 0.07, the double pendulum 0.11); straight or
folded it is 0. A posture is singular when ``s < SINGULAR_RATIO`` (0.05,
:mod:`ocr.sim.feasibility`): a sixth of a well-conditioned value, about a two-link arm bent
13° from straight. A condition number alone would call a posture well conditioned where all
singular values are small (the frame barely moves); relative to the reach, the threshold says
how much of the arm's size the frame moves per radian in its worst direction.

A singular start is moved (:func:`well_conditioned_start`) to the nearest of seeded candidates
``q0 ⊕ u`` (u uniform in ±0.25, ±0.5, ±1 rad, 48 each, the joints kept inside their limits
with :data:`~ocr.sim.feasibility.LIMIT_MARGIN`) whose s is at least three times the threshold,
with each joint's offset then undone where the conditioning does not need it (a base yaw, say);
if no candidate is that good, the best one.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.control.nullspace import bounded_joints
from ocr.robots.model import RobotModel
from ocr.sim.feasibility import LIMIT_MARGIN, SINGULAR_RATIO
from ocr.sim.route import conditioning

GRAVITY_LOAD = 0.8
"""A default start at which gravity alone needs more than this share of a joint's effort limit
moves (its PID has no torque left to track with: baxter's arm stretched sideways at q = 0)."""
GRAVITY_TARGET = 0.5
"""The share a moved start aims at (and accepts at most, when it can)."""

__all__ = ["GRAVITY_LOAD", "GRAVITY_TARGET", "SingularStartWarning", "StartConditioning",
           "describe_posture", "gravity_load", "start_conditioning", "warn_singular_start",
           "well_conditioned_start"]


class SingularStartWarning(UserWarning):
    """A start posture is at or near a singularity of the task Jacobian."""


class StartConditioning(NamedTuple):
    """How well conditioned the task is at a posture (:func:`start_conditioning`)."""

    ratio: float
    """``σ_min(J) / r_max``, the smallest task-Jacobian singular value over the reach [1/rad]."""
    singular: bool
    """Whether ``ratio < SINGULAR_RATIO``."""
    kind: str
    """``"arm stretched"``, ``"arm folded"`` or ``"singular"`` when singular, else ``""``."""


def start_conditioning(robot: RobotModel, q: np.ndarray) -> StartConditioning:
    """The singularity measure at a posture q of shape (nq,), and its kind."""
    from ocr.sim.reach import estimate_workspace

    space = estimate_workspace(robot)
    ratio = conditioning(robot, robot.model.createData(), np.asarray(q, dtype=float), space.r_max)
    if ratio >= SINGULAR_RATIO:
        return StartConditioning(ratio, False, "")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    dist = float(np.linalg.norm(data.oMf[robot.frame_id].translation[robot.axis_index]
                                - space.origin))
    kind = ("arm stretched" if dist >= 0.9 * space.r_max else
            "arm folded" if dist <= max(space.r_min, 0.0) + 0.1 * space.r_max else "singular")
    return StartConditioning(ratio, True, kind)


def gravity_load(robot: RobotModel, q: np.ndarray) -> float:
    """Largest share of a joint's effort limit that gravity alone needs at q, max_i |g_i|/τ_max,i
    (0 for joints without a finite limit)."""
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    return float(np.max(np.abs(g) / robot.effort_limit, initial=0.0))


def well_conditioned_start(robot: RobotModel, q0: np.ndarray, seed: int = 0,
                           max_load: float = GRAVITY_TARGET) -> np.ndarray:
    """A posture near q0 (nq,) with ``ratio >= 3 SINGULAR_RATIO`` and gravity needing at most
    ``max_load`` of any joint's effort (:func:`gravity_load`), inside the limits with their
    margin; the best-conditioned candidate found when none is that good. Deterministic per
    seed."""
    from ocr.sim.reach import estimate_workspace

    reach = estimate_workspace(robot).r_max
    data, model = robot.model.createData(), robot.model
    iq, _, lo, hi = bounded_joints(model)
    lo, hi = lo + LIMIT_MARGIN * (hi - lo), hi - LIMIT_MARGIN * (hi - lo)
    rng = np.random.default_rng(seed)

    def inside(u: np.ndarray) -> np.ndarray:
        q = pin.integrate(model, q0, u)
        q[iq] = np.clip(q[iq], lo, hi)
        return q

    best, best_ratio = np.asarray(q0, dtype=float), -1.0
    for spread in (0.25, 0.5, 1.0):
        us = rng.uniform(-spread, spread, (48, robot.nv))
        for u in us[np.argsort(np.linalg.norm(us, axis=1))]:
            q = inside(u)
            ratio = conditioning(robot, data, q, reach)
            if ratio >= 3 * SINGULAR_RATIO and gravity_load(robot, q) <= max_load:
                for j in np.argsort(np.abs(u)):  # undo the offsets the start needs not
                    trial = u.copy()
                    trial[j] = 0.0
                    if (conditioning(robot, data, inside(trial), reach) >= 3 * SINGULAR_RATIO
                            and gravity_load(robot, inside(trial)) <= max_load):
                        u = trial
                return inside(u)
            if ratio > best_ratio:
                best, best_ratio = q, ratio
    return best


def describe_posture(robot: RobotModel, q: np.ndarray) -> str:
    """``q = (0.12, -0.5, ...)``: the joint values [rad or m] from the neutral posture."""
    u = pin.difference(robot.model, pin.neutral(robot.model), np.asarray(q, dtype=float))
    if not np.any(np.abs(u) > 5e-4):
        return "q = 0"
    return "q = (" + ", ".join(f"{v:.3g}" if abs(v) >= 5e-4 else "0" for v in u) + ")"


def warn_singular_start(robot: RobotModel, q0: np.ndarray) -> StartConditioning:
    """Warn (:class:`SingularStartWarning`) when q0 is singular; the run keeps it."""
    found = start_conditioning(robot, q0)
    if found.singular:
        moved = well_conditioned_start(robot, q0)
        better = start_conditioning(robot, moved).ratio
        if better >= SINGULAR_RATIO:
            advice = (f"bend it, e.g. --q0 {_q0_text(robot, moved)} (in a file: q0 = "
                      f"[{_q0_text(robot, moved).replace(',', ', ')}])")
        else:  # every posture tried nearby is as bad: a poorly conditioned arm, not a posture
            advice = (f"no posture tried near it reaches {SINGULAR_RATIO} (best {better:.3f}): "
                      "give another start far from it, or a task with fewer axes (--axes)")
        warnings.warn(f"the start posture {describe_posture(robot, q0)} is singular "
                      f"({found.kind}: smallest task singular value {found.ratio:.3f} of the "
                      f"reach per rad, below {SINGULAR_RATIO}); the controllers may lose the "
                      f"path: {advice}", SingularStartWarning, stacklevel=2)
    return found


def _q0_text(robot: RobotModel, q: np.ndarray) -> str:
    u = pin.difference(robot.model, pin.neutral(robot.model), q)
    return ",".join(f"{v:.3f}" for v in u)
