"""The stabilising PD's task modes (ocr.control.loop_modes) and the default time constant they
set on arms with as many joints as task axes (ocr.control.defaults.default_time_constant).

The modes are checked against the eigenvalues of the closed loop linearised by central
differences in joint space (configurations moved with pin.integrate; gravity cancelled by the
model's own g(q)), on arms with continuous joints (nq ≠ nv), prismatic ones and redundant ones.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ocr.control.constants import LOOP_RATIO, MAX_TIME_CONSTANT, TIME_CONSTANT
from ocr.control.defaults import TASK_REGULARISATION, default_time_constant
from ocr.control.loop_modes import loop_modes
from ocr.control.types_basic import pid_defaults
from ocr.control.types_optimal import OPTIMAL_TYPES
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks.registry import make_task
from ocr.robots import load_robot

STEP = 1e-6


def _closed_loop_matrix(robot, q, kp, kd, damping):
    """∂(v, q̈)/∂(δq, v) at rest at q by central differences, of shape (2n, 2n)."""
    model, data = robot.model, robot.model.createData()
    kin = TaskKinematics(robot)
    x0, n = kin.position(q), model.nv

    def accel(dq, v):
        qq = pin.integrate(model, q, dq)
        jac = kin.jacobian(qq)
        force = -_times(kp, kin.position(qq) - x0) - _times(kd, jac.dot(v))
        tau = pin.computeGeneralizedGravity(model, data, qq) + jac.T.dot(force) - damping * v
        return pin.aba(model, data, qq, v, tau)

    cols = []
    for i in range(2 * n):
        d = np.zeros(2 * n)
        d[i] = STEP
        plus, minus = accel(d[:n], d[n:]), accel(-d[:n], -d[n:])
        cols.append(np.concatenate([d[n:] / STEP, (plus - minus) / (2 * STEP)]))
    return np.array(cols).T


def _gains(robot, q, shape="auto"):
    d = pid_defaults(robot, q, integral=False, shape=shape)
    return np.asarray(d["kp"]), np.asarray(d["kd"]), d["joint_damping"]


def _times(gain, x):
    return gain * x if gain.ndim == 1 else gain @ x


@pytest.mark.parametrize("shape", ["auto", "full"])
@pytest.mark.parametrize("arm", ["paper-arm", "random-219", "random-233", "random-293"])
def test_the_modes_of_an_arm_with_as_many_joints_as_axes_are_the_closed_loop_s(arm, shape):
    robot = load_robot(arm)  # 293: continuous joints (nq 5, nv 3); 233: two prismatic ones
    q = pin.integrate(robot.model, robot.q_home, np.full(robot.nv, 0.05))
    kp, kd, damping = _gains(robot, q, shape)
    modes = loop_modes(robot, kp, kd, q, damping)
    reference = np.linalg.eigvals(_closed_loop_matrix(robot, q, kp, kd, damping))
    key = lambda z: (round(z.real, 3), z.imag)  # noqa: E731
    np.testing.assert_allclose(sorted(modes.eigenvalues, key=key), sorted(reference, key=key),
                               rtol=1e-5, atol=1e-5 * np.abs(reference).max())
    assert modes.decay == pytest.approx(min(-reference.real), rel=1e-5)


@pytest.mark.parametrize("shape", ["auto", "full"])
@pytest.mark.parametrize("arm", ["planar-3dof", "panda", "kinova"])
def test_on_a_redundant_arm_without_joint_damping_the_task_modes_are_exact(arm, shape):
    """With B = 0 the joint-space loop has the m task pairs and 2(n − m) zero eigenvalues of the
    undriven self-motion (kinova: nq ≠ nv)."""
    robot = load_robot(arm)
    q = pin.integrate(robot.model, robot.q_home, np.full(robot.nv, 0.05))
    kp, kd, _ = _gains(robot, q, shape)
    zero = np.zeros(robot.nv)
    modes = loop_modes(robot, kp, kd, q, zero)
    reference = np.linalg.eigvals(_closed_loop_matrix(robot, q, kp, kd, zero))
    scale = np.abs(reference).max()
    for value in modes.eigenvalues:
        assert np.abs(reference - value).min() <= 1e-5 * scale, (value, reference)
    assert np.sum(np.abs(reference) < 1e-4 * scale) == 2 * (robot.nv - robot.m)


def test_a_single_axis_is_a_critically_damped_pair_at_the_design_frequency():
    """One task axis: Λ is a scalar, and K_p = 25² Λ_ε, K_d = 2·25 Λ_ε with the defaults'
    regularised Λ_ε = Λ / (1 + ε_rel) give s² + 50 s/(1 + ε_rel) + 625/(1 + ε_rel)."""
    robot = load_robot("paper-arm")
    task = make_task("position", robot, "x")
    q = robot.q_home
    d = pid_defaults(robot, q, integral=False, task=task)
    modes = loop_modes(robot, d["kp"], d["kd"], q, task=task)
    c = 1.0 + TASK_REGULARISATION
    key = lambda z: z.imag  # noqa: E731
    np.testing.assert_allclose(sorted(modes.eigenvalues, key=key),
                               sorted(np.roots([1.0, 50.0 / c, 625.0 / c]), key=key), rtol=1e-9)
    assert modes.frequency == pytest.approx(25.0 / np.sqrt(c), rel=1e-9)


@pytest.mark.parametrize("arm", ["paper-arm", "random-219", "panda"])
def test_the_slowest_mode_is_never_faster_than_the_axes_design(arm):
    """ω_min² ≤ K_p,ii (Λ⁻¹)_ii-weighted Rayleigh quotient along an axis = 25² with the default
    K_p = 25² diag(Λ): an oblique task inertia can only add slower modes."""
    robot = load_robot(arm)
    kp, kd, _ = _gains(robot, robot.q_home)
    assert loop_modes(robot, kp, kd, robot.q_home).frequency <= 25.0 * (1 + 1e-9)


def test_a_singular_posture_has_no_decay_and_gets_the_longest_time_constant():
    robot = load_robot("paper-arm")
    q = np.zeros(robot.model.nq)  # stretched: J loses a row
    kp, kd, _ = _gains(robot, robot.q_home)
    assert loop_modes(robot, kp, kd, q).decay == 0.0
    assert default_time_constant(robot, kp, kd, q) == MAX_TIME_CONSTANT


def test_the_time_constant_follows_the_slowest_mode_on_an_arm_with_n_equal_m():
    robot = load_robot("random-219")  # 3 joints, Λ spread: a 2.7/s mode at home
    q = robot.q_home
    kp, kd, damping = _gains(robot, q)
    decay = loop_modes(robot, kp, kd, q, damping).decay
    assert decay < LOOP_RATIO / TIME_CONSTANT
    assert default_time_constant(robot, kp, kd, q) == pytest.approx(LOOP_RATIO / decay)
    ctype = OPTIMAL_TYPES[1]
    assert ctype.effective(robot, {})["time_constant"] == pytest.approx(LOOP_RATIO / decay)
    stiff = ctype.effective(robot, {"kp": (100 * kp).tolist(), "kd": (10 * kd).tolist()})
    assert stiff["time_constant"] == TIME_CONSTANT  # the user's stiffer PD settles in time
    damped = ctype.effective(robot, {"joint_damping": [2.0, 0.2, 0.2]})  # the user's B counts
    modes = loop_modes(robot, kp, kd, q, np.array([2.0, 0.2, 0.2]))
    assert modes.decay != pytest.approx(decay, rel=0.1)  # (here slower: it overdamps the mode)
    assert damped["time_constant"] == pytest.approx(max(TIME_CONSTANT, LOOP_RATIO / modes.decay))


@pytest.mark.parametrize("arm", ["paper-arm", "double_pendulum"])
def test_the_bundled_arms_with_n_equal_m_keep_the_time_constant(arm):
    robot = load_robot(arm)
    kp, kd, _ = _gains(robot, robot.q_home)
    assert default_time_constant(robot, kp, kd, robot.q_home) == TIME_CONSTANT


@pytest.mark.parametrize("arm", ["random-0", "panda"])
def test_redundant_arms_keep_the_time_constant(arm):
    robot = load_robot(arm)
    assert OPTIMAL_TYPES[1].effective(robot, {})["time_constant"] == TIME_CONSTANT


def test_a_pose_task_keeps_the_time_constant():
    """n = m = 6 on the pose task: the rule was mixed there (ur10 worse, z1 better), so it does
    not apply."""
    robot = load_robot("ur10")
    kp, kd, _ = _gains(robot, robot.q_home)
    table = OPTIMAL_TYPES[1].effective(robot, {}, task=make_task("pose", robot))
    assert table["time_constant"] == TIME_CONSTANT


def test_a_given_time_constant_is_kept_and_the_gradient_rule_has_none():
    robot = load_robot("random-219")
    assert OPTIMAL_TYPES[1].effective(robot, {"time_constant": 0.02})["time_constant"] == 0.02
    assert "time_constant" not in OPTIMAL_TYPES[1].effective(robot, {"update": "gradient"})
