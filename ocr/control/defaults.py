"""Default gains for an arm that comes without any: scaled by its inertia at the start posture.

The Cartesian PID is tuned per axis as a mass-spring-damper: with Λ the task-space inertia at the
start posture q (a gain-design quantity, computed once; the controller itself never inverts a
Jacobian), K_p = Λ_ii ω², K_d = 2 ζ Λ_ii ω, K_i = K_p / T_i, or the full matrices K_p = Λ ω²,
K_d = 2 ζ Λ ω, K_i = K_p / T_i where that diagonal PD would be unstable as sampled
(:func:`default_pid_gains`). Λ is regularised relative to the
arm's own scale, Λ = (J M⁻¹ Jᵀ + ε I)⁻¹ with ε = ε_rel trace(J M⁻¹ Jᵀ)/m, so that a singular
posture (an arm straight up) bounds the stiff axis at about 1/ε_rel times a regular one instead of
producing gains of 1e11. Joint-space gains are scaled by 1/(M⁻¹)_ii, the inertia a joint feels
with the others free. Every function takes the posture q (default the robot's home).
"""

from __future__ import annotations

import numpy as np

from ocr.control.base import task_jacobian
from ocr.control.constants import (
    LIMIT_BAND,
    LIMIT_DAMPING,
    LIMIT_RATIO,
    LM_DAMPING,
    LOOP_RATIO,
    MAX_TIME_CONSTANT,
    SAMPLE_TIME,
    TIME_CONSTANT,
)
from ocr.control.gains import OptimalGains, PIDGains
from ocr.control.loop_modes import SAMPLED_TOLERANCE, loop_modes, sampled_radius
from ocr.control.nullspace import NullSpaceGains
from ocr.control.updates import GaussNewtonGains
from ocr.exceptions import GainError
from ocr.kinematics.tasks import PositionTask, Task
from ocr.robots.model import RobotModel

__all__ = ["constrains_orientation", "default_gauss_newton_gains", "default_joint_damping",
           "default_nullspace_gains", "default_optimal_gains", "default_pid_gains",
           "default_time_constant", "joint_inertia", "pd_shape", "task_inertia",
           "task_inertia_matrix", "task_size"]

PD_SHAPES = ("auto", "diagonal", "full")
"""The forms of the default PD: ``"auto"`` is diagonal unless that is unstable as sampled."""

TASK_REGULARISATION = 1e-2
"""ε_rel of the task-space inertia used for default gains."""
TASK_CONDITIONING = 10.0
"""Largest ratio between the task-space inertias of two linear axes used for default gains."""
ROTATION_CONDITIONING = float("inf")
"""Largest ratio between the task-space inertias of two rotational axes used for default gains:
none beyond the regularisation. A wrist's roll (its last joint alone) is inherently 30-250
times lighter than its pitch (the wrist carrying the tool) on the bundled arms, and a cap of 10
left the pitch axes of ur10, z1 and xarm7 at 5-8 rad/s instead of 25, with a damping ratio of
0.2-0.35: a slow orientation loop that the optimiser's task force drove unstable
(docs/method.md, "On any task")."""
NULL_MAX_RATE = 100.0
"""Largest posture bandwidth and damping rate [1/s] of a joint's null-space term on its own
inertia, a tenth of the 1 kHz sample rate."""
NULL_EFFORT_SHARE = 0.25
"""Largest share of a joint's effort limit its posture spring uses at 1 rad (and its damper at
1 rad/s) [N m/rad, N m s/rad per N m]."""


def _mass(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    return robot.mass_matrix(q)


def task_inertia(robot: RobotModel, q: np.ndarray | None = None,
                 regularisation: float = TASK_REGULARISATION,
                 conditioning: float = TASK_CONDITIONING, task: Task | None = None,
                 rotational_conditioning: float = ROTATION_CONDITIONING) -> np.ndarray:
    """Diagonal of the regularised task-space inertia Λ at q (default home), shape (m,):
    [kg] on linear axes, [kg m²] on rotational ones.

    At a singular posture (an arm stretched straight up, for instance) Λ is unbounded along the
    lost directions, and gains proportional to it would be absurd. ε = ε_rel trace(J M⁻¹ Jᵀ)/m
    is added to J M⁻¹ Jᵀ, and each Λ_ii is capped at ``conditioning`` times the smallest one of
    its kind (``rotational_conditioning`` on rotational axes, default no cap), so default
    stiffnesses stay within that factor of each other across the task axes. The regularisation
    alone already bounds a rotational axis near a wrist singularity (at about m / ε_rel times
    the roll's inertia); a cap there would tie the wrist's pitch gains to its roll's, which is
    inherently far lighter (:data:`ROTATION_CONDITIONING`).

    Axes of both kinds are made commensurate first: with W = diag(task.weights) (1 on linear
    axes, the task's length scale L [m] on rotational ones) the weighted Jacobian W J is in
    metres throughout; Λ_W is regularised and capped as above, and Λ_ii = w_i² Λ_W,ii, so a
    rotational axis gets the inertia of a point at L from its axis.

    Args:
        robot: The arm.
        q: Posture, of shape (nq,); default the robot's home.
        regularisation: ε_rel.
        conditioning: Largest ratio between two linear axes' Λ_W,ii.
        task: The task (default the robot's position task).
        rotational_conditioning: Largest ratio between two rotational axes' Λ_W,ii.
    """
    task = _task(robot, task)
    weights = task.weights
    lam = np.clip(np.diag(_regularised_inertia(robot, q, task, regularisation)), 1e-3, None)
    for kind in set(task.units):  # the cap within each kind of axis: a light wrist's roll
        rows = np.array([u == kind for u in task.units])  # must not soften the position
        cap = rotational_conditioning if kind == "rad" else conditioning
        lam[rows] = np.minimum(lam[rows], cap * lam[rows].min())
    return lam * weights**2


def task_inertia_matrix(robot: RobotModel, q: np.ndarray | None = None,
                        regularisation: float = TASK_REGULARISATION,
                        task: Task | None = None) -> np.ndarray:
    """The regularised task-space inertia Λ at q (default home), the full matrix of shape
    (m, m), in the units of :func:`task_inertia`.

    Λ = W (W J M⁻¹ Jᵀ W + ε I)⁻¹ W with ε as in :func:`task_inertia`, and no cap: a PD
    K = ω² Λ puts every task mode near ω whatever Λ's principal axes, so a heavy direction
    gets a stiffness its inertia matches (the regularisation bounds it near a singularity).
    """
    task = _task(robot, task)
    weights = task.weights
    lam = _regularised_inertia(robot, q, task, regularisation)
    return weights[:, None] * lam * weights[None, :]


def _regularised_inertia(robot: RobotModel, q: np.ndarray | None, task: Task,
                         regularisation: float) -> np.ndarray:
    """Λ_W = (W J M⁻¹ Jᵀ W + ε I)⁻¹ at q (default home), symmetric, of shape (m, m), with
    ε = ``regularisation`` · trace(W J M⁻¹ Jᵀ W)/m."""
    q = robot.q_home if q is None else np.asarray(q, dtype=float)
    jac = task.weights[:, None] * task_jacobian(task, q)
    m = jac.shape[0]
    inv_lambda = jac @ np.linalg.solve(_mass(robot, q), jac.T)
    eps = regularisation * max(float(np.trace(inv_lambda)) / m, 1e-12)
    lam = np.linalg.inv(inv_lambda + eps * np.eye(m))
    return 0.5 * (lam + lam.T)


def constrains_orientation(task: Task | None) -> bool:
    """Whether ``task`` has a rotational axis (an orientation or pose task); None: the robot's
    position task, which has none."""
    return task is not None and "rad" in task.units


def _task(robot: RobotModel, task: Task | None) -> Task:
    return PositionTask(robot) if task is None else task


def task_size(robot: RobotModel, task: Task | None) -> int:
    """m of ``task``, or of the robot's position task when None."""
    return robot.m if task is None else task.m


def joint_inertia(robot: RobotModel, q: np.ndarray | None = None) -> np.ndarray:
    """1 / (M⁻¹(q))_ii [kg m²], of shape (n,): the inertia joint i feels with the others free."""
    q = robot.q_home if q is None else np.asarray(q, dtype=float)
    return 1.0 / np.diag(np.linalg.inv(_mass(robot, q)))


def default_pid_gains(robot: RobotModel, bandwidth: float = 25.0, damping: float = 1.0,
                      integral_time: float | None = 1.0, q: np.ndarray | None = None,
                      task: Task | None = None, sample_time: float | None = SAMPLE_TIME,
                      shape: str = "auto") -> PIDGains:
    """PID gains giving each task axis a natural frequency ``bandwidth`` [rad/s] at q
    (N/m on linear axes, N m/rad on rotational ones: :func:`task_inertia`).

    The integral gain is K_p / integral_time [1/s], which removes the gravity sag of an arm
    without gravity compensation in about ``integral_time`` seconds; None gives K_i = 0 (when
    the Gauss-Newton optimiser owns the steady state).

    ``shape`` (:func:`pd_shape`): ``"diagonal"`` scales each axis by Λ_ii; ``"full"`` uses the
    matrix Λ (:func:`task_inertia_matrix`), which places every mode near ``bandwidth``;
    ``"auto"`` is diagonal unless that PD is unstable as sampled at ``sample_time`` [s] (None:
    not checked, diagonal). Where Λ's principal axes are strongly oblique the diagonal PD puts one
    damping mode far past the bandwidth (random-382: 3 080/s, past 2/T_s at 1 ms) and slows
    others; the full one does neither, but it would change the stabilising part of every arm,
    so it is the default only where the diagonal one cannot run.
    """
    if pd_shape(robot, q, task, sample_time, shape, bandwidth, damping) == "full":
        lam = task_inertia_matrix(robot, q, task=task)
    else:
        lam = task_inertia(robot, q, task=task)
    kp = lam * bandwidth**2
    ki = 0.0 if integral_time is None else kp / integral_time
    return PIDGains.create(lam.shape[0], kp, 2.0 * damping * lam * bandwidth, ki)


def pd_shape(robot: RobotModel, q: np.ndarray | None = None, task: Task | None = None,
             sample_time: float | None = None, shape: str = "auto", bandwidth: float = 25.0,
             damping: float = 1.0) -> str:
    """The form of the default PD, ``"diagonal"`` or ``"full"`` (:func:`default_pid_gains`).

    ``"auto"`` is ``"full"`` where the diagonal default (``bandwidth`` [rad/s] and ``damping``
    ratio, with the default joint damping) has a spectral radius past 1 as sampled at
    ``sample_time`` (:func:`ocr.control.loop_modes.sampled_radius`), else ``"diagonal"``; on a
    task with rotational axes it is always ``"diagonal"``: on the pose task of the random
    family the full matrix was mixed (docs/method.md, "The PD's form"), and the run's warning
    says when the diagonal one is unstable as sampled.

    Raises:
        GainError: ``shape`` is not one of :data:`PD_SHAPES`.
    """
    if shape not in PD_SHAPES:
        raise GainError(f"pd_shape = {shape!r}: must be one of {', '.join(map(repr, PD_SHAPES))}")
    if shape != "auto":
        return shape
    if sample_time is None or constrains_orientation(task):
        return "diagonal"
    lam = task_inertia(robot, q, task=task)
    rho = sampled_radius(robot, bandwidth**2 * lam, 2.0 * damping * bandwidth * lam,
                         sample_time, q, default_joint_damping(robot, q=q, task=task), task)
    return "full" if rho > 1 + SAMPLED_TOLERANCE else "diagonal"


def default_optimal_gains(robot: RobotModel, gamma: float = 0.1, q: np.ndarray | None = None,
                          task: Task | None = None) -> OptimalGains:
    """Optimal-part gains in the spirit of Table 4: K_o = α = 10 per axis, γ per joint.

    γ_i = gamma · M_ii(q) / (0.05 kg m²): the sensitivities scale like M⁻¹, so scaling
    the step by the joint's inertia gives light wrist joints and heavy shoulders comparable
    steps (0.05 kg m² is the paper arm's shoulder inertia at its home).
    """
    mass = robot.mass_matrix(None if q is None else np.asarray(q, dtype=float))
    return OptimalGains.create(task_size(robot, task), robot.nv, 10.0, 10.0,
                               gamma * np.diag(mass) / 0.05)


def default_joint_damping(robot: RobotModel, rate: float = 10.0, q: np.ndarray | None = None,
                          task: Task | None = None) -> np.ndarray:
    """Joint damping B_i = 2 rate / (M⁻¹(q))_ii [N m s/rad], of shape (n,).

    ``1 / (M⁻¹)_ii`` is the inertia joint i feels when the other joints are free, so each
    joint's own velocity decays at about ``2 rate`` [1/s] whatever the chain. (Scaling by
    diag(M) instead over-damps the proximal joints of long chains, whose diag(M) includes the
    whole distal chain, and the sampled loop then goes unstable: a 5-link planar arm already
    oscillates.) Zero on arms with as many joints as task axes, where the Cartesian PD damps
    every direction.
    """
    if robot.nv == task_size(robot, task):
        return np.zeros(robot.nv)
    return 2.0 * rate * joint_inertia(robot, q)


def default_gauss_newton_gains() -> GaussNewtonGains:
    """T_c = 20 ms, λ_rel = 1e-2, ramp and guard on (docs/method.md); the controller types
    lengthen T_c on a position task with n = m (:func:`default_time_constant`)."""
    return GaussNewtonGains.create(TIME_CONSTANT, LM_DAMPING, True, True)


def default_time_constant(robot: RobotModel, kp: np.ndarray, kd: np.ndarray,
                          q: np.ndarray | None = None, task: Task | None = None,
                          joint_damping: np.ndarray | None = None) -> float:
    """Default Gauss-Newton T_c [s]: TIME_CONSTANT; on a position task with as many joints as
    task axes, LOOP_RATIO / σ_min when that is longer (at most MAX_TIME_CONSTANT).

    σ_min is the slowest decay rate of the Cartesian PD at q (:func:`loop_modes`). With n = m
    the PD's K_d is the arm's only damping (:func:`default_joint_damping` is zero), and a mode
    slower than the axes' 25 rad/s keeps the damping ratio ω/25: the step at 20 ms outruns it
    and drives it (random-219: 0.61 mm at 20 ms, 0.030 at 0.074 s, where the PID with gravity
    has 0.052). A redundant arm's joint damping damps those modes, and there a longer T_c only
    slowed the optimiser down (random-263-zero: 0.94 mm at 20 ms, 3.55 at 0.1 s). Tasks with
    rotational axes keep TIME_CONSTANT: on the pose task the rule was mixed (ur10 0.119 →
    0.139 mm, z1 0.022 → 0.019; docs/method.md).

    Args:
        robot: The arm.
        kp: K_p per task axis, of shape (m,).
        kd: K_d per task axis, of shape (m,).
        q: Posture, of shape (nq,); default the robot's home.
        task: The task (default the robot's position task).
        joint_damping: B per joint [N m s/rad], of shape (n,); default
            :func:`default_joint_damping` (zero with n = m).
    """
    if robot.nv != task_size(robot, task) or constrains_orientation(task):
        return TIME_CONSTANT
    if joint_damping is None:
        joint_damping = default_joint_damping(robot, q=q, task=task)
    modes = loop_modes(robot, kp, kd, q, joint_damping, task=task)
    if not modes.decay > LOOP_RATIO / MAX_TIME_CONSTANT:
        return MAX_TIME_CONSTANT
    return max(TIME_CONSTANT, LOOP_RATIO / modes.decay)


def default_nullspace_gains(robot: RobotModel, q: np.ndarray | None = None,
                            bandwidth: float = 10.0, damping: float = 1.0,
                            limit_ratio: float = LIMIT_RATIO, limit_band: float = LIMIT_BAND,
                            metric: str | None = None, task: Task | None = None
                            ) -> NullSpaceGains | None:
    """Null-space gains scaled by the joints' inertia at q, or None when n == m.

    K_n = bandwidth² Ĩ_i, B_n = 2 damping bandwidth Ĩ_i, k_l = limit_ratio K_n with
    Ĩ_i = sqrt(I_i max_j I_j), I_i = 1/(M⁻¹(q))_ii (:func:`joint_inertia`). Scaling by I_i alone
    would make light wrist joints the cheapest way to absorb the task's motion (the posture's
    equilibrium minimises Σ K_n,i d_i² over the self-motion manifold), and they wander to their
    limits; the geometric mean halves that preference (on a log scale). Two caps keep a light,
    weak joint's own loop sound: its posture bandwidth and damping rate on its own inertia stay
    below :data:`NULL_MAX_RATE` (a wrist 3·10⁴ times lighter than the base got a damping rate
    of 3600/s, which a 1 kHz loop cannot hold), and its spring and damper use at most
    :data:`NULL_EFFORT_SHARE` of its effort limit at 1 rad and 1 rad/s from rest (a 0.05 N m
    wrist got 1.7 N m/rad). The barrier is ``limit_ratio`` times stiffer than the posture
    spring at the edge of its band (``limit_band`` of each range), and its damper
    c_l = :data:`~ocr.control.constants.LIMIT_DAMPING` √``limit_ratio`` B_n keeps its damping
    ratio at three times the posture's where it is stiff (:mod:`ocr.control.nullspace`: without
    it the barrier rings, a 48 mm whip on random-122-zero). The projector's metric is
    M⁻¹ at the rest posture (``metric``, :mod:`ocr.control.nullspace`): the kinematic projector
    lets the posture torque accelerate the tool, by far the most on light joints. On a task
    with rotational axes (:func:`constrains_orientation`) the default metric is the identity
    instead: the wrist is then in the task, not in the null space, and only the kinematic
    projector keeps the posture torque from pushing on the task at the slow rates a path is
    followed at (J P = 0); with M⁻¹ frozen at the rest posture, (J Jᵀ)⁻¹ J P u is a task force,
    and on xarm7's pose task it and the joint damping left pid+g+oc 10.6 mm / 365 mrad behind
    (0.111 mm / 1.17 mrad without both; docs/method.md, "On any task").
    """
    if robot.nv <= task_size(robot, task):
        return None
    if metric is None:
        metric = "identity" if constrains_orientation(task) else "inertia"
    own = joint_inertia(robot, q)
    inertia = np.sqrt(own * own.max())
    effort = np.asarray(robot.effort_limit, dtype=float)
    kn = np.minimum.reduce([bandwidth**2 * inertia, NULL_MAX_RATE**2 * own,
                            NULL_EFFORT_SHARE * effort])
    bn = np.minimum.reduce([2.0 * damping * bandwidth * inertia,
                            2.0 * damping * NULL_MAX_RATE * own, NULL_EFFORT_SHARE * effort])
    return NullSpaceGains.create(robot.nv, kn, bn, limit_ratio * kn, limit_band, metric=metric,
                                 limit_damping=LIMIT_DAMPING * np.sqrt(limit_ratio) * bn)
