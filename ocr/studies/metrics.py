"""Metrics of one closed-loop run for redundant arms: self-motion, joint-limit margin,
manipulability and torque effort, from a :class:`~ocr.sim.SimResult` and its
:class:`~ocr.robots.RobotModel`.

Joint quantities live in the tangent space (n = nv entries; continuous joints included), in rad
for revolute and m for prismatic joints. Integrals of the state use the trapezoidal rule over the
logged samples; the torque integral uses the zero-order hold the controller applied
(τ_k over [t_k, t_k+1)). The null space of J is the exact one, from the SVD: singular values
below ``1e-10 σ_max`` count as zero.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.exceptions import ResultsError, RobotError
from ocr.kinematics import TaskKinematics
from ocr.robots.joints import JointInfo
from ocr.robots.model import RobotModel
from ocr.sim.simulate import SimResult

__all__ = [
    "JointLimitMargin",
    "Manipulability",
    "NullSpaceDrift",
    "TorqueEffort",
    "joint_limit_margin",
    "manipulability",
    "null_space_drift",
    "null_space_projectors",
    "redundancy_metrics",
    "torque_effort",
]

_RCOND = 1e-10


class NullSpaceDrift(NamedTuple):
    """Joint motion that does not move the task point (self-motion)."""

    self_motion: float
    """``∫ |(I - J⁺ J) v| dt`` over the run [rad]."""
    net: float
    """``|(I - J⁺ J)(q_T) (q_T ⊖ q_0)|``: net displacement in the final null space [rad]."""
    path_length: float
    """Total joint path length ``∫ |v| dt`` [rad]."""
    fraction: float | None
    """``self_motion / path_length``, or None for a run without motion."""


class JointLimitMargin(NamedTuple):
    """Closest approach to a joint position limit (negative: the limit was crossed)."""

    margin: float | None
    """Minimum over time and limited joints of the distance to the nearer limit [rad or m]."""
    fraction: float | None
    """Minimum over time and limited joints of that distance over the joint's range."""
    joint: str | None
    """Joint that came closest (in distance)."""
    time: float | None
    """When it did [s]."""
    joints: int
    """Number of joints with finite limits that were considered (continuous joints are skipped)."""


class Manipulability(NamedTuple):
    """Yoshikawa's manipulability ``w = sqrt(det(J Jᵀ))`` along the run [m^m/rad^m]."""

    min: float
    mean: float
    final: float
    time_of_min: float
    """When the minimum occurred [s]."""


class TorqueEffort(NamedTuple):
    """Control effort of the applied (saturated) torque."""

    integral: float
    """``∫ |τ|² dt`` with τ held over each period [N² m² s]."""
    rms: float | None
    """``sqrt(integral / T)`` [N m], or None for a run of one sample."""
    peak: float
    """Largest joint torque magnitude [N m]."""


def _check(result: SimResult, robot: RobotModel | None = None) -> None:
    if result.t.shape[0] == 0:
        raise ResultsError(f"the {result.controller!r} run has no samples (it stopped at the "
                           f"first step: {result.message}); rerun it before measuring")
    if robot is not None and (result.q.shape[1] != robot.nq or result.v.shape[1] != robot.nv):
        raise RobotError(f"the run has nq = {result.q.shape[1]}, nv = {result.v.shape[1]} but "
                         f"{robot.name} has nq = {robot.nq}, nv = {robot.nv}; pass the robot "
                         "the run was made with")


def _trapezoid(values: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t)))


_SIX = ("x", "y", "z", "rx", "ry", "rz")


def _jacobians(result: SimResult, robot: RobotModel) -> np.ndarray:
    """The task Jacobians along the run (K, m, n): the robot's position axes, or for an
    orientation or pose task (``meta["task"]``) the rows of the frame's world-aligned Jacobian
    on its axes (linear and angular velocity: the same null space as the task's error
    Jacobian ``A J_ω`` wherever A is invertible)."""
    labels = (result.meta.get("task") or {}).get("labels") if isinstance(result.meta, dict) \
        else None
    if labels:
        rows = [_SIX.index(label) for label in labels]
        data = robot.model.createData()
        out = []
        for q in result.q:
            jac = pin.computeFrameJacobian(robot.model, data, q, robot.frame_id,
                                           pin.LOCAL_WORLD_ALIGNED)
            out.append(np.reshape(jac, (6, robot.nv))[rows])
        return np.stack(out)
    kin = TaskKinematics(robot)
    return np.stack([kin.jacobian(q) for q in result.q])


def null_space_projectors(jacobians: np.ndarray) -> np.ndarray:
    """``I - J⁺ J`` for a stack of Jacobians (K, m, n), of shape (K, n, n)."""
    _, s, vt = np.linalg.svd(jacobians, full_matrices=False)
    rank = s > _RCOND * s[..., :1]
    v_r = vt * rank[..., None]
    return np.eye(jacobians.shape[-1]) - np.swapaxes(v_r, -1, -2) @ v_r


def null_space_drift(result: SimResult, robot: RobotModel) -> NullSpaceDrift:
    """Self-motion of the run: integral of the null-space speed and net null-space drift.

    The null space is Euclidean (``I - J⁺ J``, the complement of the minimum-norm joint motion):
    a controller that resolves redundancy another way (e.g. OSC's inertia-weighted inverse)
    shows self-motion even when it tracks perfectly.
    """
    _check(result, robot)
    proj = null_space_projectors(_jacobians(result, robot))
    speed = np.linalg.norm(np.einsum("kij,kj->ki", proj, result.v), axis=1)
    self_motion = _trapezoid(speed, result.t)
    path = _trapezoid(np.linalg.norm(result.v, axis=1), result.t)
    net = float(np.linalg.norm(proj[-1] @ pin.difference(robot.model, result.q[0],
                                                         result.q[-1])))
    return NullSpaceDrift(self_motion, net, path, self_motion / path if path > 0 else None)


def joint_limit_margin(result: SimResult, robot: RobotModel) -> JointLimitMargin:
    """Closest approach of the run to a position limit, in rad (m) and as a fraction of range."""
    _check(result, robot)
    joints = JointInfo.of(robot).limits
    if not joints:
        return JointLimitMargin(None, None, None, None, 0)
    idx = np.array([j.index for j in joints])
    lo, hi = np.array([j.lower for j in joints]), np.array([j.upper for j in joints])
    q = result.q[:, idx]
    dist = np.minimum(q - lo, hi - q)  # (K, joints)
    k, j = np.unravel_index(np.argmin(dist), dist.shape)
    return JointLimitMargin(float(dist[k, j]), float(np.min(dist / (hi - lo))), joints[j].name,
                            float(result.t[k]), len(joints))


def manipulability(result: SimResult, robot: RobotModel) -> Manipulability:
    """``sqrt(det(J Jᵀ))`` of the task Jacobian along the run: min, mean, final."""
    _check(result, robot)
    jac = _jacobians(result, robot)
    # Product of the singular values = sqrt(det(J Jᵀ)), without the determinant's round-off
    # (~1e-10 after the square root) at singular configurations.
    w = np.prod(np.linalg.svd(jac, compute_uv=False), axis=-1)
    k = int(np.argmin(w))
    return Manipulability(float(w[k]), float(np.mean(w)), float(w[-1]), float(result.t[k]))


def torque_effort(result: SimResult) -> TorqueEffort:
    """``∫ |τ|² dt`` (zero-order hold), its RMS over the run and the peak joint torque."""
    _check(result)
    sq = np.sum(result.tau**2, axis=1)
    integral = float(np.sum(sq[:-1] * np.diff(result.t)))
    duration = float(result.t[-1] - result.t[0])
    rms = float(np.sqrt(integral / duration)) if duration > 0 else None
    return TorqueEffort(integral, rms, float(np.max(np.abs(result.tau))))


def redundancy_metrics(result: SimResult, robot: RobotModel) -> dict:
    """All the metrics above as one flat, JSON-serialisable dictionary.

    Keys: ``controller``, ``status``, ``n``, ``m``, ``redundancy`` (n - m), ``null_*``,
    ``limit_*``, ``manipulability_*`` and ``torque_*``; values are str, int, float or None.
    """
    drift = null_space_drift(result, robot)
    limit = joint_limit_margin(result, robot)
    manip = manipulability(result, robot)
    effort = torque_effort(result)
    out: dict = {"controller": result.controller, "status": result.status, "n": robot.nv,
                 "m": robot.m, "redundancy": robot.nv - robot.m}
    groups = (("null", drift), ("limit", limit), ("manipulability", manip),
              ("torque", effort))
    for prefix, record in groups:
        for key, value in record._asdict().items():
            out[f"{prefix}_{key}"] = value
    return out
