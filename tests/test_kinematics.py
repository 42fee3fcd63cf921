"""Task kinematics against central finite differences on the configuration manifold."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import BUILTINS, DATA, robot

from ocr.checks.finite_diff import fd_task_derivatives
from ocr.kinematics import TaskKinematics

# Built-ins with their default locks, plus variants: Panda with its fingers free (9 dof, the
# fingers move no frame on the hand), planar arms on one axis, a mixed continuous/prismatic tree.
CASES = [(name, {}) for name in BUILTINS] + [
    ("panda", {"lock": {}}),
    ("paper-arm", {"axes": "z"}),
    ("planar-3dof", {"axes": "x"}),
    ("kinova", {"axes": "xz"}),
    ("planar-7", {}),  # generated, redundant (n = 7, m = 2)
    (str(DATA / "mixed_joints.urdf"), {}),
    (str(DATA / "mixed_joints.urdf"), {"frame": "l3"}),
]
IDS = [f"{name.split('/')[-1]}-{'-'.join(f'{k}={v}' for k, v in kw.items())}" for name, kw in CASES]


def _robot(name, kwargs):
    return robot(name, **{k: (tuple(v) if isinstance(v, dict) else v) for k, v in kwargs.items()})


@pytest.mark.parametrize(("name", "kwargs"), CASES, ids=IDS)
def test_task_derivatives_match_finite_differences(name, kwargs, rng):
    arm = _robot(name, kwargs)
    kin = TaskKinematics(arm)
    for _ in range(3):
        q = arm.random_configuration(rng)
        v = rng.standard_normal(arm.nv)
        force = rng.standard_normal(arm.m) * 10.0
        state = kin.compute(q, v)
        ref = fd_task_derivatives(kin, q, v, force)
        scale = 1.0 + np.abs(ref["J"]).max()
        assert state.J.shape == (arm.m, arm.nv)
        np.testing.assert_allclose(state.J, ref["J"], atol=1e-8 * scale)
        np.testing.assert_allclose(state.N, ref["N"], atol=1e-7 * scale)
        np.testing.assert_allclose(state.dJtF_dq(force), ref["dJtF_dq"], atol=1e-7 * scale * 10)
        np.testing.assert_allclose(state.x, kin.position(q), atol=1e-14)
        np.testing.assert_allclose(state.xdot, state.J @ v, atol=1e-14)


@pytest.mark.parametrize("name", ["kinova", "panda", "planar-3dof"])
def test_N_agrees_with_pinocchio_velocity_derivatives(name, rng):
    """math.md: LOCAL_WORLD_ALIGNED dv/dq is taken at a fixed point; add skew(ω) J_lin."""
    arm = robot(name)
    kin = TaskKinematics(arm)
    model, data = arm.model, arm.model.createData()
    q, v = arm.random_configuration(rng), rng.standard_normal(arm.nv)
    pin.computeForwardKinematicsDerivatives(model, data, q, v, np.zeros(arm.nv))
    dv_dq, _ = pin.getFrameVelocityDerivatives(model, data, arm.frame_id,
                                               pin.LOCAL_WORLD_ALIGNED)
    omega = pin.getFrameVelocity(model, data, arm.frame_id, pin.LOCAL_WORLD_ALIGNED).angular
    lin = pin.getFrameJacobian(model, data, arm.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    corrected = (dv_dq[:3] + pin.skew(omega) @ lin)[arm.axis_index]
    np.testing.assert_allclose(kin.compute(q, v).N, corrected, atol=1e-10)
    # ... and the uncorrected derivative is really different (the pitfall is real here).
    assert np.abs(dv_dq[:3][arm.axis_index] - corrected).max() > 1e-3


def test_hessian_is_zero_outside_the_support_chain(rng):
    arm = robot(str(DATA / "mixed_joints.urdf"))
    kin = TaskKinematics(arm)
    state = kin.compute(arm.random_configuration(rng), rng.standard_normal(arm.nv))
    side = arm.joint_names.index("j_side")
    assert np.all(state.J[:, side] == 0.0)
    assert np.all(state.H[side] == 0.0) and np.all(state.H[:, side] == 0.0)


def test_paper_arm_closed_form_jacobian(rng):
    """(14)-(15): x = l1 c1 + l2 c12, paper-y (world z) = l1 s1 + l2 s12."""
    arm = robot("paper-arm")
    kin = TaskKinematics(arm)
    l1, l2 = 0.175, 0.130
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q.sum()), np.cos(q.sum())
        np.testing.assert_allclose(kin.position(q), [l1 * c1 + l2 * c12, l1 * s1 + l2 * s12],
                                   atol=1e-14)
        expected = [[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]]
        np.testing.assert_allclose(kin.jacobian(q), expected, atol=1e-14)


@pytest.mark.parametrize("name", BUILTINS + [str(DATA / "mixed_joints.urdf")])
def test_second_parser_agrees_on_the_frame_position(name):
    """yourdfpy's forward kinematics of the same (locked) URDF text matches Pinocchio's."""
    from ocr.checks.crosscheck import crosscheck_forward_kinematics

    check = crosscheck_forward_kinematics(robot(name), samples=3)
    if name == "double_pendulum":  # its tip is a frame the registry adds, not a URDF link
        assert check is None
        return
    assert check is not None and check.ok, check
