"""Update rules, gravity feed-forward and null-space terms in the whole closed loop.

The whole-loop finite-difference check of S: the optimiser's state frozen at ±h along each of its
coordinates (τ_o for the gradient rule, F_o for the Gauss-Newton rule), the closed loop re-run,
the central difference of q(T), q̇(T) compared with S_q(T), S_v(T) and of I(T) with ∂I/∂state.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot
from golden import ATOL, RTOL

from ocr.checks.closed_loop import _wiggle
from ocr.control import OnlineOptimalController, OptimalGains, PIDGains
from ocr.control.defaults import (
    default_joint_damping,
    default_nullspace_gains,
    default_pid_gains,
)
from ocr.control.nullspace import NullSpaceGains
from ocr.control.updates import GaussNewtonGains, gauss_newton_step
from ocr.exceptions import GainError
from ocr.kinematics import TaskKinematics
from ocr.sim import Plant, simulate
from ocr.sim.mismatch import scale_masses
from ocr.sim.trajectories import Circle


def _rel(value, reference):
    return float(np.max(np.abs(value - reference)) / np.max(np.abs(reference)))


def _loop_fd(arm, *, update="gauss-newton", gravity=True, null=True, limit=None,
             duration=0.5, h=1e-5, band=None):
    """(S_q, S_v, gradient, FD of each, saturated fraction) at the last sample."""
    kin = TaskKinematics(arm)
    trajectory = _wiggle(arm, 0.03)
    cols = arm.m if update == "gauss-newton" else arm.nv
    ns = default_nullspace_gains(arm) if null else None
    if ns is not None and band is not None:  # a barrier active over the whole run
        ns = NullSpaceGains.create(arm.nv, ns.stiffness, ns.damping, ns.limit_stiffness, band)

    def run(state0):
        kw = {"force_o0": state0} if update == "gauss-newton" else {"tau_o0": state0}
        ctrl = OnlineOptimalController(
            arm, default_pid_gains(arm), OptimalGains.create(arm.m, arm.nv, 1.0, 5.0, 0.0),
            torque_limit=limit, freeze=True, joint_damping=default_joint_damping(arm),
            update=update, gravity_feedforward=gravity, nullspace=ns, **kw)
        res = simulate(Plant(arm.model, substeps=1), ctrl, trajectory, duration, arm.q_home,
                       task_position=kin.position)
        return res, ctrl

    nominal, ctrl = run(np.zeros(cols))
    s_q, s_v, _ = ctrl.sample_sensitivities
    fd_q, fd_v, fd_g = np.zeros((arm.nv, cols)), np.zeros((arm.nv, cols)), np.zeros(cols)
    for j in range(cols):
        delta = np.zeros(cols)
        delta[j] = h
        plus, minus = run(delta)[0], run(-delta)[0]
        fd_q[:, j] = pin.difference(arm.model, minus.q[-1], plus.q[-1]) / (2 * h)
        fd_v[:, j] = (plus.v[-1] - minus.v[-1]) / (2 * h)
        fd_g[j] = (plus.cost[-1] - minus.cost[-1]) / (2 * h)
    sat = float(nominal.saturated.any(axis=1).mean())
    return s_q, s_v, ctrl.gradient.copy(), fd_q, fd_v, fd_g, sat


# (arm, update, torque limit); kinova has continuous joints (nq = 9, nv = 6).
LOOP_CASES = [
    ("planar-3dof", "gauss-newton", None), ("planar-3dof", "gauss-newton", 0.8),
    ("planar-3dof", "gradient", None),
    ("kinova", "gauss-newton", None),
    pytest.param("kinova", "gauss-newton", 4.0, marks=pytest.mark.slow),
    pytest.param("kinova", "gradient", None, marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "update", "limit"), LOOP_CASES)
def test_whole_loop_sensitivities_with_gravity_and_null_space(name, update, limit):
    s_q, s_v, grad, fd_q, fd_v, fd_g, sat = _loop_fd(robot(name), update=update, limit=limit)
    if limit is None:
        assert sat == 0.0
    else:
        assert sat > 0.1
    assert np.max(np.abs(fd_q)) > 1e-6
    assert _rel(s_q, fd_q) < 1e-5
    assert _rel(s_v, fd_v) < 1e-5
    assert _rel(grad, fd_g) < 1e-5


def test_whole_loop_sensitivities_with_an_active_limit_barrier():
    """A band of 45 % of each range keeps the barrier on for the whole run (panda)."""
    s_q, s_v, _, fd_q, fd_v, _, _ = _loop_fd(robot("panda"), band=0.45, duration=0.3)
    assert _rel(s_q, fd_q) < 1e-5
    assert _rel(s_v, fd_v) < 1e-5


def test_dropping_the_gravity_derivative_breaks_the_check(monkeypatch):
    """The check can fail: with ∂g/∂q zeroed in D, S no longer matches the loop's FD."""
    from ocr.control import nullspace

    original = nullspace.GravityTerm.evaluate

    def no_derivative(self, q):
        g, dg = original(self, q)
        return g, np.zeros_like(dg)

    monkeypatch.setattr(nullspace.GravityTerm, "evaluate", no_derivative)
    s_q, _, _, fd_q, _, _, _ = _loop_fd(robot("planar-3dof"), null=False, duration=0.3)
    assert _rel(s_q, fd_q) > 1e-3


def _circle_run(arm, model, pid, *, update, torque_limit, gravity=False, duration=1.5,
                null=None, optimal=None, damping=None):
    kin = TaskKinematics(arm)
    x0 = kin.position(arm.q_home)
    traj = Circle(x0 - np.array([0.03] + [0.0] * (arm.m - 1)), 0.03, 2.0, (0, arm.m - 1))
    ctrl = OnlineOptimalController(
        arm, pid, optimal or OptimalGains.create(arm.m, arm.nv, 10.0, 10.0, 1.0),
        model=model, torque_limit=torque_limit, update=update, gravity_feedforward=gravity,
        nullspace=null, joint_damping=default_joint_damping(arm) if damping is None else damping)
    return simulate(Plant(model, substeps=2), ctrl, traj, duration, arm.q_home,
                    task_position=TaskKinematics(arm, model).position)


@pytest.mark.parametrize("name", ["planar-3dof", pytest.param("kinova", marks=pytest.mark.slow)])
def test_gauss_newton_is_scale_free_and_the_gradient_is_not(name):
    """Masses ×10 with every gain and bound ×10: the Gauss-Newton error trajectory is the
    same; the gradient rule's (same γ) is not."""
    arm = robot(name)
    heavy = scale_masses(arm.model, 10.0)
    base = default_pid_gains(arm, integral_time=None)
    scaled = PIDGains.create(arm.m, 10 * base.kp, 10 * base.kd, 0.0)
    limit = arm.effort_limit
    ns = default_nullspace_gains(arm)
    ns10 = NullSpaceGains.create(arm.nv, 10 * ns.stiffness, 10 * ns.damping,
                                 10 * ns.limit_stiffness, ns.limit_band, metric=ns.metric)
    for update, same in (("gauss-newton", True), ("gradient", False)):
        a = _circle_run(arm, arm.model, base, update=update, torque_limit=limit,
                        gravity=True, null=ns)
        b = _circle_run(arm, heavy, scaled, update=update, torque_limit=10 * limit,
                        gravity=True, null=ns10, damping=10 * default_joint_damping(arm))
        scale = np.max(np.abs(a.true_error))
        diff = np.max(np.abs(a.true_error - b.true_error)) / scale
        if same:
            assert diff < 1e-6, diff
            assert np.max(np.abs(a.tau_o)) > 1e-3
        else:
            assert diff > 1e-2, diff


def test_gauss_newton_step_solves_the_damped_least_squares_problem(rng):
    g, w, k_o = rng.normal(size=(3, 3)), rng.normal(size=3), np.array([1.0, 2.0, 3.0])
    step = gauss_newton_step(g, w, k_o, 0.05, 1e-2)
    normal = g.T @ np.diag(k_o) @ g
    lam = 1e-2 * np.trace(normal) / 3
    np.testing.assert_allclose((normal + lam * np.eye(3)) @ step, 0.05 * g.T @ (k_o * w))
    np.testing.assert_array_equal(gauss_newton_step(np.zeros((3, 3)), w, k_o, 0.05, 1e-2), 0)
    assert GaussNewtonGains.create(0.02).rate(0.01, 1e-3) == pytest.approx(0.025)
    assert GaussNewtonGains.create(0.02, ramp=False).rate(0.0, 1e-3) == pytest.approx(0.05)


@pytest.mark.parametrize("kwargs", [{"time_constant": 0.0}, {"damping": -1.0},
                                    {"time_constant": float("inf")}, {"ramp": "yes"}])
def test_bad_gauss_newton_settings_are_refused(kwargs):
    with pytest.raises(GainError):
        GaussNewtonGains.create(**kwargs)


def test_bad_update_options_are_refused():
    arm = robot("planar-3dof")
    pid, opt = default_pid_gains(arm), OptimalGains.create(2, 3, 1.0, 1.0, 0.1)
    with pytest.raises(GainError, match="update"):
        OnlineOptimalController(arm, pid, opt, update="newton")
    with pytest.raises(GainError, match="sample time"):
        OnlineOptimalController(arm, pid, opt, update="gauss-newton",
                                gauss_newton=GaussNewtonGains.create(1e-4))
    with pytest.raises(GainError, match="force_o0"):
        OnlineOptimalController(arm, pid, opt, update="gauss-newton", force_o0=[1.0])


def test_paper_gradient_path_is_unchanged():
    """The paper's controller (gradient, per-sample γ, clamp) through the one period of both
    rules: pinned within the regression tolerance against values of the unextended
    implementation (main at 487302b)."""
    arm = robot("paper-arm")
    pid = PIDGains.create(2, [600, 900], 90, -4.8)
    opt = OptimalGains.create(2, 2, [17, 4], [17, 4], [0.3, 0.5], gamma_units="per-sample")
    ctrl = OnlineOptimalController(arm, pid, opt, torque_limit=3.5)
    kin = TaskKinematics(arm)

    def trajectory(t):
        from ocr.control import Target
        return Target(np.array([0.15, 0.1 * np.sin(t) - 0.1]), np.array([0.0, 0.1 * np.cos(t)]))

    res = simulate(Plant(arm.model), ctrl, trajectory, 2.0, np.radians([-90.0, 0.0]),
                   task_position=kin.position)
    # Within the suite's floating-point tolerance (tests/golden.py), not bit for bit.
    np.testing.assert_allclose(res.tau_o[-1], PAPER_TAU_O_2S, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(res.q[-1], PAPER_Q_2S, rtol=RTOL, atol=ATOL)


PAPER_TAU_O_2S = [0.8778927655610693, 0.03365567479667153]
PAPER_Q_2S = [-0.9006379669455393, 2.148080202003771]
