"""Closed-loop check of the controller's sensitivities and gradient by finite differences.

With the optimiser frozen and its state perturbed by ±h along each coordinate (τ_o for the
paper's gradient update, the task force F_o for the Gauss-Newton update), the central
difference of the simulated closed-loop q(t), q̇(t) must equal the controller's S_q(t), S_v(t),
and the difference of the cost I(t) its gradient. Every term of the controller enters: the PID
with its Hessian, the joint damping, the gravity feed-forward, the null-space posture and
joint-limit barrier with the projector's derivative, and saturation. Used by ``ocr verify`` and
by the tests.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ocr.checks.kinematics import Check
from ocr.control import OnlineOptimalController, OptimalGains, PIDGains, Target
from ocr.control.constants import SAMPLE_TIME
from ocr.control.defaults import (
    default_joint_damping,
    default_nullspace_gains,
    default_pid_gains,
)
from ocr.control.loop_modes import SAMPLED_TOLERANCE, sampled_radius
from ocr.control.nullspace import NullSpaceGains
from ocr.exceptions import DivergenceError
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks import OrientationTarget, PoseTarget, Task
from ocr.robots.model import RobotModel
from ocr.sim.plant import Plant
from ocr.sim.simulate import simulate

SHORT_CHECK = 0.25
"""[s] The closed-loop check's horizon when 0.5 s is too long for finite differences: where
the loop's sensitivities grow by orders of magnitude over the run (random-485's frozen pid+oc:
|S| of 1.4e6 at 0.5 s, 16 at 0.25 s), the differences of any usable step are nonlinear (they
approach the analytic value only as h → 0: 3e3, 5.7e4, 7.3e5 at h = 1e-7, 1e-8, 1e-9)."""

__all__ = ["SHORT_CHECK", "SensitivityComparison", "compare_sensitivities", "sampled_softening",
           "verify_closed_loop"]


class SensitivityComparison(NamedTuple):
    """Analytic and finite-difference closed-loop derivatives at the end of a run."""

    s_q: np.ndarray
    """Controller's S_q = ∂q/∂(state), of shape (n, k) (k = n for τ_o, m for F_o)."""
    s_v: np.ndarray
    """Controller's S_v = ∂q̇/∂(state), of shape (n, k)."""
    gradient: np.ndarray
    """Controller's ∂I/∂(state), of shape (k,)."""
    fd_s_q: np.ndarray
    """Central difference of q(T) (via pinocchio.difference), of shape (n, k)."""
    fd_s_v: np.ndarray
    """Central difference of q̇(T), of shape (n, k)."""
    fd_gradient: np.ndarray
    """Central difference of I(T), of shape (k,)."""
    saturated_fraction: float
    """Fraction of samples with a saturated joint in the nominal run."""


def _wiggle(robot: RobotModel, amplitude: float, q0: np.ndarray | None = None,
            omega: float = 2.0):
    """A small sinusoid from the start position, inwards (towards the workspace's centre), so
    that it stays reachable even from a stretched, singular start."""
    from ocr.sim.reach import estimate_workspace

    x0 = TaskKinematics(robot).position(robot.q_home if q0 is None else q0)
    inward = estimate_workspace(robot).origin - x0
    diagonal = np.ones(robot.m) / np.sqrt(robot.m)
    direction = 0.5 * diagonal + (inward / np.linalg.norm(inward)
                                  if np.linalg.norm(inward) > 1e-9 else 0.0)
    direction /= np.linalg.norm(direction)

    def trajectory(t: float) -> Target:
        return Target(x0 + amplitude * np.sin(omega * t) * direction,
                      amplitude * omega * np.cos(omega * t) * direction)

    return trajectory


def _task_wiggle(task: Task, amplitude: float, q0: np.ndarray, omega: float = 2.0):
    """A target of the task's type from its value at q0: the position along a diagonal by
    ``amplitude`` sin(ω t), the orientation turned by 3 ``amplitude`` sin(ω t) rad about a fixed
    oblique axis (world angular velocity exactly that rate times the axis)."""
    held = task.hold(q0)
    axis = np.array([1.0, -2.0, 3.0]) / np.sqrt(14.0)
    diagonal = np.ones(3) / np.sqrt(3.0)

    def rotation(t: float) -> tuple[np.ndarray, np.ndarray]:
        angle, rate = 3 * amplitude * np.sin(omega * t), 3 * amplitude * omega * np.cos(omega * t)
        return pin.exp3(axis * angle) @ held.rotation, axis * rate

    if task.kind == "orientation":
        return lambda t: OrientationTarget(*rotation(t))

    def pose(t: float) -> PoseTarget:
        rot, rate = rotation(t)
        return PoseTarget(held.x + amplitude * np.sin(omega * t) * diagonal,
                          amplitude * omega * np.cos(omega * t) * diagonal, None, rot, rate)

    return pose


def compare_sensitivities(
    robot: RobotModel, *, pid: PIDGains | None = None, optimal: OptimalGains | None = None,
    duration: float = 0.5, torque_limit: ArrayLike | None = None, q0: np.ndarray | None = None,
    amplitude: float = 0.03, h: float = 1e-5, sensitivity: str = "closed-loop",
    scheme: str = "rk4", substeps: int = 1, plant_substeps: int = 1,
    joint_damping: ArrayLike | None = None, update: str = "gradient",
    gravity_feedforward: bool = False, nullspace: NullSpaceGains | None = None,
    task: Task | None = None, richardson: bool = False,
) -> SensitivityComparison:
    """Run the frozen closed loop nominally and with its optimiser state at ±h e_j; compare
    the controller's sensitivities and gradient with the central differences at the last
    sample.

    Args:
        robot: The arm and its task.
        pid, optimal: Gains (default: the arm's PID defaults at q0, K_o = 1, α = 5).
        duration: Simulated time [s].
        torque_limit: Torque bound [N m] (saturation enters D).
        q0: Start posture, of shape (nq,); default home.
        amplitude: Of the wiggle trajectory along the task diagonal [m].
        h: Finite-difference step of the state [N m or N].
        sensitivity, scheme, substeps: As in :class:`~ocr.control.OnlineOptimalController`.
        plant_substeps: Plant RK4 steps per period.
        joint_damping: Joint damping (default the arm's).
        update: ``"gradient"`` (state τ_o) or ``"gauss-newton"`` (state F_o).
        gravity_feedforward, nullspace: The extra terms of the controller.
        task: The task (default the robot's position task); an orientation or pose task
            follows a wiggle of its position and a turn about a fixed oblique axis.
        richardson: Also difference with h/2 and extrapolate, (4 D(h/2) − D(h)) / 3: the
            O(h²) truncation error cancels. Where the loop is strongly nonlinear over the
            run (|S| in the thousands), the plain difference's truncation alone can exceed
            the check's tolerance (random-470-zero: 2.0e-5 at h = 1e-5, 2.0e-7 at 1e-6).
    """
    q0 = robot.q_home if q0 is None else np.asarray(q0, dtype=float)
    m = robot.m if task is None else task.m
    pid = pid or default_pid_gains(robot, q=q0, task=task)
    optimal = optimal or OptimalGains.create(m, robot.nv, 1.0, 5.0, 0.0)
    kin = TaskKinematics(robot)
    trajectory = _wiggle(robot, amplitude, q0) if task is None else \
        _task_wiggle(task, amplitude, q0)
    damping = (default_joint_damping(robot, q=q0, task=task) if joint_damping is None
               else joint_damping)
    gauss_newton = update == "gauss-newton"
    cols = m if gauss_newton else robot.nv

    def run(state0):
        start = {"force_o0": state0} if gauss_newton else {"tau_o0": state0}
        ctrl = OnlineOptimalController(robot, pid, optimal, torque_limit=torque_limit,
                                       sensitivity=sensitivity, scheme=scheme,
                                       substeps=substeps, freeze=True, joint_damping=damping,
                                       update=update, gravity_feedforward=gravity_feedforward,
                                       nullspace=nullspace, task=task, **start)
        res = simulate(Plant(robot.model, substeps=plant_substeps), ctrl, trajectory,
                       duration, q0, task_position=kin.position if task is None else None,
                       task=task)
        return res, ctrl

    nominal, ctrl = run(np.zeros(cols))
    s_q, s_v, _ = ctrl.sample_sensitivities
    s_q, s_v = s_q[:, :cols], s_v[:, :cols]
    n = robot.nv

    def differences(step):
        fd_q, fd_v, fd_g = np.zeros((n, cols)), np.zeros((n, cols)), np.zeros(cols)
        for j in range(cols):
            delta = np.zeros(cols)
            delta[j] = step
            plus, _ = run(delta)
            minus, _ = run(-delta)
            fd_q[:, j] = pin.difference(robot.model, minus.q[-1], plus.q[-1]) / (2 * step)
            fd_v[:, j] = (plus.v[-1] - minus.v[-1]) / (2 * step)
            fd_g[j] = (plus.cost[-1] - minus.cost[-1]) / (2 * step)
        return fd_q, fd_v, fd_g

    fd_q, fd_v, fd_g = differences(h)
    if richardson:
        half_q, half_v, half_g = differences(0.5 * h)
        fd_q, fd_v, fd_g = ((4.0 * half_q - fd_q) / 3.0, (4.0 * half_v - fd_v) / 3.0,
                            (4.0 * half_g - fd_g) / 3.0)
    return SensitivityComparison(s_q, s_v, ctrl.gradient[:cols].copy(), fd_q, fd_v, fd_g,
                                 float(nominal.saturated.any(axis=1).mean()))


def _rows(cmp: SensitivityComparison, what: str, state: str, tolerance: float) -> list[Check]:
    rows = []
    for label, mine, ref in ((f"{what} S_q = dq/d{state}", cmp.s_q, cmp.fd_s_q),
                             (f"{what} S_v = dqdot/d{state}", cmp.s_v, cmp.fd_s_v),
                             (f"{what} gradient dI/d{state}", cmp.gradient, cmp.fd_gradient)):
        abs_err = float(np.max(np.abs(mine - ref)))
        rel = abs_err / max(float(np.max(np.abs(ref))), 1e-12)
        rows.append(Check(label, abs_err, rel, tolerance))
    return rows


def verify_closed_loop(robot: RobotModel, seed: int = 0, tolerance: float = 1e-5,
                       q0: np.ndarray | None = None, pid: PIDGains | None = None,
                       task: Task | None = None) -> list[Check]:
    """``ocr verify`` rows: the closed-loop sensitivities and gradient against finite
    differences of the simulated loop, for the paper's gradient update (state τ_o) and for the
    scale-free update with every extra term the defaults use (state F_o: gravity feed-forward,
    and on a redundant arm the null-space posture and joint-limit barrier).

    The check is about derivatives, not tuning: gains that make the short check run diverge,
    or whose PD is unstable as sampled (:func:`sampled_softening`), are softened (bandwidth
    halved, up to four times) until it stays bounded. A case whose central differences miss
    the tolerance is differenced again with Richardson extrapolation (``richardson``), which
    removes their truncation error; if it still misses, over :data:`SHORT_CHECK` (its rows
    then say so), and the 0.5 s rows are reported only when that fails too.

    Args:
        robot: The arm and its task.
        seed: Unused (the check is deterministic).
        tolerance: Largest relative error that passes.
        q0: Start posture, of shape (nq,); default home.
        pid: PID gains (e.g. from a configuration); default the arm's at q0.
        task: The task (default the robot's position task); the rows name a task of another
            kind.
    """
    del seed
    q0 = robot.q_home if q0 is None else np.asarray(q0, dtype=float)
    base = pid or default_pid_gains(robot, q=q0, task=task)
    null = default_nullspace_gains(robot, q=q0, task=task)
    label = "" if task is None or task.kind == "position" else f" on the {task.kind} task"
    cases = (("closed-loop", "tau_o", {"update": "gradient"}),
             ("closed-loop (gauss-newton, g" + (", null space)" if null else ")"), "F_o",
              {"update": "gauss-newton", "gravity_feedforward": True, "nullspace": null}))
    rows: list[Check] = []
    for what, state, options in cases:
        gains, _ = sampled_softening(robot, base, q0, task)
        for _ in range(5):
            try:
                cmp = compare_sensitivities(robot, pid=gains, q0=q0, task=task, **options)
                break
            except DivergenceError:
                gains = _softened(gains)
        else:
            rows.append(Check(f"{what}{label}: the check run diverged", np.inf, np.inf,
                              tolerance))
            continue
        found = _rows(cmp, what + label, state, tolerance)
        if not all(c.ok for c in found):  # truncation or a real error: extrapolate to tell
            found = _rows(compare_sensitivities(robot, pid=gains, q0=q0, task=task,
                                                richardson=True, **options),
                          what + label, state, tolerance)
        if not all(c.ok for c in found):  # a loop too sensitive for differences: shorter
            short = _rows(compare_sensitivities(robot, pid=gains, q0=q0, task=task,
                                                richardson=True, duration=SHORT_CHECK,
                                                **options),
                          f"{what}{label} over {SHORT_CHECK:g} s", state, tolerance)
            found = short if all(c.ok for c in short) else found
        rows += found
    return rows


def _softened(gains: PIDGains) -> PIDGains:
    """The PID's bandwidth halved: K_p and K_i / 4, K_d / 2."""
    return PIDGains.create(gains.m, gains.kp / 4.0, gains.kd / 2.0, gains.ki / 4.0,
                           gains.integral_limit)


def sampled_softening(robot: RobotModel, pid: PIDGains, q0: np.ndarray,
                      task: Task | None = None, sample_time: float = SAMPLE_TIME
                      ) -> tuple[PIDGains, int]:
    """The check's PID softened until its PD is stable as sampled at q0, and how many halvings
    of the bandwidth that took (0: as given; at most 4).

    An unstable sampled loop (:func:`~ocr.control.loop_modes.sampled_radius`; random-382's
    default PD at 1 ms) grows a disturbance by ρ per period, and over the check's 500 periods
    its finite differences overflow: that says nothing about the derivatives.
    """
    damping = default_joint_damping(robot, q=q0, task=task)
    for halvings in range(5):
        rho = sampled_radius(robot, pid.kp, pid.kd, sample_time, q0, damping, task)
        if rho <= 1 + SAMPLED_TOLERANCE or halvings == 4:
            return pid, halvings
        pid = _softened(pid)
    raise AssertionError("unreachable")  # pragma: no cover
