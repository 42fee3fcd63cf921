"""Every controller type on every task: built from the registry with the task's defaults, each
one pulls the tool back to a pose it was moved away from (position and orientation)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.control.controller_type import BuildContext
from ocr.control.defaults import default_pid_gains, task_inertia
from ocr.control.registry import CONTROLLERS
from ocr.kinematics.tasks import OrientationTarget, PoseTask, PositionTask, make_task
from ocr.sim.plant import Plant

TYPES = ("pid", "pid+g", "pid+oc", "pid+g+oc", "osc", "ik+pd")


def _hold(arm, task, ctype: str, duration: float = 0.6):
    """Start 0.1 rad away (every joint) from the posture whose task value is the target."""
    goal = task.hold(arm.q_home)
    q0 = arm.integrate(arm.q_home, np.full(arm.nv, 0.1))
    ctrl = CONTROLLERS[ctype].build(arm, {}, BuildContext(q0=q0, task=task))
    plant = Plant(arm.model, substeps=2)
    q, v = q0.copy(), np.zeros(arm.nv)
    ctrl.reset(q, v)
    first = None
    for k in range(int(duration / ctrl.sample_time)):
        tau = ctrl.step(k * ctrl.sample_time, q, v, goal)
        if first is None:
            first = task.weights * ctrl.signals.e
        q, v = plant.step(q, v, tau, ctrl.sample_time)
    return first, task.weights * task.error(q, goal), ctrl


@pytest.mark.parametrize("ctype", TYPES)
@pytest.mark.parametrize(("kind", "axes"), [("pose", None), ("orientation", None)])
def test_every_controller_pulls_the_tool_back_on_a_rotational_task(ctype, kind, axes):
    arm = robot("panda")
    task = make_task(kind, arm, axes)
    start, end, ctrl = _hold(arm, task, ctype)
    assert ctrl.m == task.m and ctrl.task.kind == kind
    if ctype == "pid":  # no gravity model: it holds with a sag, but it must not run away
        assert np.linalg.norm(end) < 2.0 * np.linalg.norm(start)
        return
    assert np.linalg.norm(end) < 0.3 * np.linalg.norm(start), (start, end)


@pytest.mark.parametrize("name", ["panda", "ur10"])
def test_rotational_default_gains_are_arm_scaled_in_n_m_per_rad(name):
    """K_p,rot = L² Λ_W ω² [N m/rad]; a pose task's linear rows are at least the position
    task's (holding the orientation makes the frame heavier to move: the inverse of the full
    J M⁻¹ Jᵀ bounds the inverse of its linear block from above), the rotational ones of the
    order of L² times them. The conditioning cap acts within each kind: on ur10 a cap over all
    six axes tied the position gains to the light wrist roll's (347 against 4339 N/m)."""
    arm = robot(name)
    pose, position = PoseTask(arm), PositionTask(arm, axes="xyz")
    kp_pose = default_pid_gains(arm, task=pose).kp
    kp_pos = default_pid_gains(arm, task=position).kp
    lam = task_inertia(arm, task=pose)
    np.testing.assert_allclose(kp_pose, lam * 25.0**2)
    assert np.all(kp_pose[:3] >= 0.99 * kp_pos)
    ratio = kp_pose[3:] / kp_pose[:3].mean()
    assert np.all((ratio > 5e-3 * 0.1**2) & (ratio < 10 * 0.1**2)), ratio  # light wrists: low


def test_a_task_on_another_model_is_rebuilt_on_the_controllers():
    arm = robot("panda")
    other = pin.Model(arm.model)
    task = PoseTask(arm, "xyz rz")
    ctrl = CONTROLLERS["pid+g+oc"].build(arm, {}, BuildContext(model=other, task=task))
    assert ctrl.task.model is other and ctrl.task.labels == task.labels
    target = OrientationTarget.fixed(np.eye(3))
    with pytest.raises(AttributeError):
        ctrl.step(0.0, arm.q_home, np.zeros(arm.nv), target)  # a pose task needs a pose target
