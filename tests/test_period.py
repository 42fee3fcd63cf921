"""The optimiser's period is a function of (parameters, state, measurement, target): it leaves
its inputs alone, gives the same result for the same inputs, and a state handed to another
controller continues the run identically. The seam a compiled period plugs into."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.control import CartesianPID, OnlineOptimalController, Target
from ocr.control.defaults import (
    default_gauss_newton_gains,
    default_joint_damping,
    default_nullspace_gains,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.control.period import OptimiserState, optimal_period
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks import PoseTarget, PoseTask


def _controller(name: str, update: str) -> OnlineOptimalController:
    arm = robot(name)
    gn = update == "gauss-newton"
    return OnlineOptimalController(
        arm, default_pid_gains(arm), default_optimal_gains(arm), update=update,
        gauss_newton=default_gauss_newton_gains() if gn else None,
        joint_damping=default_joint_damping(arm), gravity_feedforward=gn,
        nullspace=default_nullspace_gains(arm) if gn else None)


def _samples(ctrl: OnlineOptimalController, steps: int, seed: int = 0):
    """Measurements along a small wiggle about home and a target off the start."""
    arm = ctrl.robot
    rng = np.random.default_rng(seed)
    x0 = TaskKinematics(arm).position(arm.q_home)
    target = Target(x0 + 0.02, np.full(arm.m, 0.05))
    for k in range(steps):
        q = arm.integrate(arm.q_home, 0.05 * np.sin(0.3 * k + np.arange(arm.nv)))
        yield 1e-3 * k, q, 0.1 * rng.standard_normal(arm.nv), target


CASES = [("planar-3dof", "gradient"), ("panda", "gauss-newton"), ("kinova", "gauss-newton")]


@pytest.mark.parametrize(("name", "update"), CASES)
def test_the_period_leaves_its_inputs_alone_and_repeats_exactly(name, update):
    ctrl = _controller(name, update)
    for t, q, v, target in _samples(ctrl, 5):
        ctrl.step(t, q, v, target)
    state = ctrl.state
    before = [np.array(a, copy=True) for a in state[:5]]
    t, q, v, target = next(_samples(ctrl, 1, seed=3))
    q_in, v_in = q.copy(), v.copy()
    one = optimal_period(ctrl.params, ctrl.workspace, state, t, q, v, target)
    two = optimal_period(ctrl.params, ctrl.workspace, state, t, q, v, target)
    for a, b in zip(before, state[:5], strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(q, q_in)
    np.testing.assert_array_equal(v, v_in)
    np.testing.assert_array_equal(one.tau, two.tau)
    for a, b in zip(one.state[:5], two.state[:5], strict=True):
        np.testing.assert_array_equal(a, b)
    assert one.state.samples == state.samples + 1
    assert not np.array_equal(one.state.s_q, state.s_q)  # it did advance


@pytest.mark.parametrize(("name", "update"), CASES)
def test_a_state_handed_to_another_controller_continues_the_run(name, update):
    first, second = _controller(name, update), _controller(name, update)
    samples = list(_samples(first, 12))
    for t, q, v, target in samples[:6]:
        first.step(t, q, v, target)
    second.state = first.state
    for t, q, v, target in samples[6:]:
        np.testing.assert_array_equal(first.step(t, q, v, target),
                                      second.step(t, q, v, target))
    cols = first.params.columns
    assert first.state.decision.shape == (cols,) and first.s_q.shape == (first.n, cols)


def test_the_state_starts_where_the_options_say():
    ctrl = _controller("panda", "gauss-newton")
    assert ctrl.state == ctrl.state._replace()  # a NamedTuple value
    fresh = OptimiserState.initial(ctrl.params, np.ones(3))
    np.testing.assert_array_equal(fresh.decision, 1.0)
    assert fresh.s_q.shape == (7, 3) and fresh.s_z.shape == (3, 3) and fresh.samples == 0


def test_a_subclass_reset_is_not_called_on_a_half_built_object():
    """The PID's constructor sets its own state; it does not call an overridden reset()."""

    class Logged(CartesianPID):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.log = []

        def reset(self, q=None, v=None):
            super().reset(q, v)
            self.log.append("reset")

    arm = robot("paper-arm")
    ctrl = Logged(arm, default_pid_gains(arm))
    assert ctrl.log == [] and ctrl.z.shape == (2,)
    ctrl.reset()
    assert ctrl.log == ["reset"]


def _pose_run(ctrl, task, q0, duration: float = 0.15):
    """A closed loop on the nominal plant with a moving pose target; returns (q, v, cost)."""
    from ocr.sim.plant import Plant

    start = task.hold(q0)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

    def target(t):
        s, sd = 0.2 * np.sin(2.0 * t), 0.4 * np.cos(2.0 * t)
        rot = pin.exp3(axis * s) @ start.rotation
        return PoseTarget(start.x + 0.02 * s, 0.02 * sd * np.ones(3), None, rot, axis * sd)

    plant = Plant(ctrl.model, substeps=1)
    q, v = q0.copy(), np.zeros(ctrl.n)
    ctrl.reset(q, v)
    for k in range(int(round(duration / ctrl.sample_time))):
        tau = ctrl.step(k * ctrl.sample_time, q, v, target(k * ctrl.sample_time))
        cost = ctrl.signals.cost
        q, v = plant.step(q, v, tau, ctrl.sample_time)
    return q, v, cost


# (arm, pose axes, update): panda is redundant (null space on), kinova has continuous joints
# (nq = 9, nv = 6) and a square pose task, planar-3dof a planar pose (x, z and the turn ry).
POSE_CASES = [("panda", "xyz rx ry rz", "gauss-newton"), ("kinova", "xyz rx ry rz", "gauss-newton"),
              ("planar-3dof", "xz ry", "gradient")]


@pytest.mark.parametrize(("name", "axes", "update"), POSE_CASES)
def test_pose_task_sensitivities_match_closed_loop_finite_differences(name, axes, update):
    """S = ∂(q, q̇)/∂u of a whole loop with a pose task (rotation error by the log map, its
    exact Jacobian, N and H) against central differences of the loop itself."""
    arm = robot(name)
    task = PoseTask(arm, axes)
    gn = update == "gauss-newton"
    q0 = arm.q_home

    def build(start):
        kw = {"force_o0": start} if gn else {"tau_o0": start}
        return OnlineOptimalController(
            arm, default_pid_gains(arm, q=q0, task=task),
            default_optimal_gains(arm, q=q0, task=task), update=update, freeze=True,
            joint_damping=default_joint_damping(arm, q=q0, task=task),
            gravity_feedforward=gn, nullspace=default_nullspace_gains(arm, q=q0, task=task),
            task=task, **kw)

    ctrl = build(None)
    cols = ctrl.params.columns
    q_end, _, _ = _pose_run(ctrl, task, q0)
    s_q, s_v = ctrl.s_q, ctrl.s_v
    h = 1e-4 if gn else 1e-5
    fd_q, fd_v = np.zeros_like(s_q), np.zeros_like(s_v)
    for j in range(cols):
        delta = np.zeros(cols)
        delta[j] = h
        qp, vp, _ = _pose_run(build(delta), task, q0)
        qm, vm, _ = _pose_run(build(-delta), task, q0)
        fd_q[:, j] = pin.difference(arm.model, qm, qp) / (2 * h)
        fd_v[:, j] = (vp - vm) / (2 * h)
    scale = max(np.abs(fd_q).max(), 1e-12)
    assert np.abs(s_q - fd_q).max() / scale < 1e-5
    assert np.abs(s_v - fd_v).max() / max(np.abs(fd_v).max(), 1e-12) < 1e-5
    assert np.abs(fd_q).max() > 1e-8  # the check is not vacuous
    assert ctrl.m == task.m and ctrl.state.decision.shape == (cols,)


def test_the_weighted_gauss_newton_step_is_the_plain_step_in_metres():
    """ΔF = η (Gᵀ K G + λ W⁻²)⁻¹ Gᵀ K w with K = W K_o W and λ from the weighted G: the same
    closed form as the step in the coordinates W w [m/s], W⁻¹ F [N]; W = I gives the plain
    step."""
    from ocr.control.updates import gauss_newton_step

    rng = np.random.default_rng(4)
    g, w = rng.standard_normal((6, 6)), rng.standard_normal(6)
    k_o, weights = np.full(6, 10.0), np.array([1, 1, 1, 0.1, 0.1, 0.1])
    step = gauss_newton_step(g, w, k_o, 0.05, 1e-2, weights)
    big_w = np.diag(weights)
    k = big_w @ np.diag(k_o) @ big_w
    gw = big_w @ g @ big_w
    lam = 1e-2 * np.trace(gw.T @ np.diag(k_o) @ gw) / 6
    expected = 0.05 * np.linalg.solve(g.T @ k @ g + lam * np.diag(weights**-2.0), g.T @ k @ w)
    np.testing.assert_allclose(step, expected, rtol=1e-10)
    np.testing.assert_array_equal(gauss_newton_step(g, w, k_o, 0.05, 1e-2),
                                  gauss_newton_step(g, w, k_o, 0.05, 1e-2, None))
    assert not np.allclose(step, gauss_newton_step(g, w, k_o, 0.05, 1e-2), rtol=1e-3)
