"""The optimiser's period is a function of (parameters, state, measurement, target): it leaves
its inputs alone, gives the same result for the same inputs, and a state handed to another
controller continues the run identically. The seam a compiled period plugs into."""

from __future__ import annotations

import numpy as np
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
