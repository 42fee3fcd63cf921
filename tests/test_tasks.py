"""The task seam (ocr.kinematics.tasks): every derivative against central finite differences.

The references are ocr.checks.task_derivatives' (as ``ocr verify`` will use them): configurations
move with ``pinocchio.integrate`` (kinova and random-10 have continuous joints, nq ≠ nv;
random-10 and mixed_joints also prismatic ones); time derivatives follow a motion
``q(t) = q ⊕ (t v + ½ t² a)`` against a moving target whose rotation turns about a changing axis.
Each check is also shown to fail when its derivative is scaled by 1.01.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import DATA, robot

from ocr.checks import moving_target, task_derivative_pairs, verify_task
from ocr.checks.finite_diff import fd_derivative
from ocr.control.base import Target
from ocr.exceptions import AxesError
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks import (
    TASKS,
    OrientationTarget,
    OrientationTask,
    PoseTask,
    PositionTarget,
    PositionTask,
    angular_hessian,
    make_task,
    split_axes,
)
from ocr.kinematics.tasks.so3 import (
    inv_right_jacobian,
    inv_right_jacobian_derivative,
    log_coefficients,
    slerp,
)

MIXED = str(DATA / "mixed_joints.urdf")
# (robot, task kind, axes): planar arms on their plane, redundant panda and planar-3dof,
# continuous joints on kinova and random-10, a prismatic joint and a side branch on mixed_joints.
CASES = [
    ("paper-arm", "position", None), ("paper-arm", "orientation", "y"),
    ("planar-3dof", "pose", "xz ry"), ("planar-3dof", "orientation", "ry"),
    ("panda", "position", None), ("panda", "orientation", None), ("panda", "pose", None),
    ("kinova", "orientation", "rx rz"), ("kinova", "pose", None),
    ("ur5", "pose", "x y z rz"), ("random-10", "pose", None),
    (MIXED, "pose", "xyz rz"),
]
IDS = [f"{r.split('/')[-1]}-{k}-{a or 'default'}".replace(" ", "") for r, k, a in CASES]
H = 1e-6


def _close(analytic, reference, rtol=1e-6):
    """The FD check: max |analytic − reference| within rtol of the reference's size (at least
    1e-2: a derivative that is zero, as on a planar arm's rotation, leaves only the rounding
    noise of the differences, about 1e-9)."""
    scale = max(np.abs(reference).max(), 1e-2)
    return float(np.abs(np.asarray(analytic) - reference).max()) <= rtol * scale


@pytest.mark.parametrize(("name", "kind", "axes"), CASES, ids=IDS)
def test_task_derivatives_match_central_differences(name, kind, axes, rng):
    arm = robot(name)
    task = make_task(kind, arm, axes)
    for _ in range(2):
        q = arm.random_configuration(rng)
        v, qdd = rng.standard_normal(arm.nv), rng.standard_normal(arm.nv)
        target_at = moving_target(task, q, rng)
        pairs = task_derivative_pairs(task, q, v, qdd, target_at, rng.standard_normal(task.m) * 10)
        state = task.evaluate(q, v, target_at(0.0))
        assert state.e.shape == state.edot.shape == state.bias.shape == (task.m,)
        assert state.J.shape == state.N.shape == (task.m, arm.nv)
        assert state.H.shape == (arm.nv, arm.nv, task.m)
        for key, (analytic, reference) in pairs.items():
            assert _close(analytic, reference), (key, np.abs(analytic - reference).max())
        for mine, full in zip(task.first_order(q, v, target_at(0.0)),
                              (state.e, state.edot, state.J), strict=True):
            np.testing.assert_allclose(mine, full, rtol=0, atol=1e-13)


@pytest.mark.parametrize(("name", "kind", "axes"), [CASES[2], CASES[6], CASES[8]],
                         ids=[IDS[2], IDS[6], IDS[8]])
def test_each_check_fails_on_a_derivative_scaled_by_1_01(name, kind, axes, rng):
    arm = robot(name)
    task = make_task(kind, arm, axes)
    q = arm.random_configuration(rng)
    v, qdd = rng.standard_normal(arm.nv), rng.standard_normal(arm.nv)
    pairs = task_derivative_pairs(task, q, v, qdd, moving_target(task, q, rng),
                                  rng.standard_normal(task.m) * 10)
    for key, (analytic, reference) in pairs.items():
        assert _close(analytic, reference), key
        assert not _close(1.01 * analytic, reference), key


def test_first_order_agrees_with_evaluate(rng):
    arm = robot("kinova")
    task = PoseTask(arm)
    q = arm.random_configuration(rng)
    v = rng.standard_normal(arm.nv)
    target = moving_target(task, q, rng)(0.0)
    state = task.evaluate(q, v, target)
    for mine, full in zip(task.first_order(q, v, target), (state.e, state.edot, state.J),
                          strict=True):
        np.testing.assert_allclose(mine, full, rtol=0, atol=1e-13)
    np.testing.assert_allclose(task.error(q, target), state.e, atol=0)
    assert np.abs(task.error(q, task.hold(q))).max() < 1e-12


@pytest.mark.parametrize("name", ["paper-arm", "planar-3dof", "panda", "kinova", "ur5",
                                  "random-10", MIXED])
def test_position_task_is_bit_for_bit_todays_task_kinematics(name, rng):
    arm = robot(name)
    task, kin = PositionTask(arm), TaskKinematics(arm)
    assert task.labels == tuple(arm.axes) and task.units == ("m",) * arm.m
    assert PositionTarget._fields == Target._fields  # the kinematics layer's twin of Target
    for _ in range(3):
        q, v = arm.random_configuration(rng), rng.standard_normal(arm.nv)
        target = Target(rng.standard_normal(arm.m), rng.standard_normal(arm.m))
        force = rng.standard_normal(arm.m)
        old, new = kin.compute(q, v), task.evaluate(q, v, target)
        assert np.array_equal(new.e, target.x - old.x)
        assert np.array_equal(new.edot, target.xd - old.xdot)
        for mine, today in ((new.J, old.J), (new.N, old.N), (new.H, old.H),
                            (new.value, old.x), (new.velocity, old.xdot),
                            (new.dJtF_dq(force), old.dJtF_dq(force))):
            assert np.array_equal(mine, today)
        x, xdot, J = kin.first_order(q, v)
        e, edot, J1 = task.first_order(q, v, target)
        assert np.array_equal(e, target.x - x) and np.array_equal(edot, target.xd - xdot)
        assert np.array_equal(J1, J)
        assert np.array_equal(new.bias, -old.N.dot(v))


@pytest.mark.parametrize("name", ["panda", "kinova", "random-10"])
def test_angular_hessian_matches_pinocchio(name, rng):
    """``computeJointKinematicHessians``: pin 4.1.0 hands the (6, n, n) tensor back with its
    memory order scrambled; read C-flat and reshaped in Fortran order it is ∂J[:, c]/∂q_k at
    [:, c, k], and its angular rows are exactly ω_k × ω_c (k < c)."""
    arm = robot(name)
    model, data = arm.model, arm.model.createData()
    q = arm.random_configuration(rng)
    joint = model.frames[arm.frame_id].parentJoint
    pin.computeJointJacobians(model, data, q)
    pin.computeJointKinematicHessians(model, data, q)
    raw = pin.getJointKinematicHessian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
    hess = raw.reshape(-1).reshape((6, model.nv, model.nv), order="F")
    jac_w = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)[3:]
    mine = angular_hessian(jac_w)
    np.testing.assert_allclose(mine, hess[3:].transpose(1, 2, 0), rtol=0, atol=1e-15)
    fd = fd_derivative(model, q, lambda qq: pin.computeFrameJacobian(
        model, model.createData(), qq, arm.frame_id, pin.LOCAL_WORLD_ALIGNED)[3:], H)
    np.testing.assert_allclose(mine, fd.transpose(1, 2, 0), atol=1e-8)


@pytest.mark.parametrize("theta", [0.0, 1e-9, 1e-4, 0.05, 0.2999, 0.3001, 1.0, 2.5,
                                   np.pi - 1e-6, np.pi])
def test_log_map_jacobian_and_its_derivative(theta, rng):
    axis = rng.standard_normal(3)
    phi = theta * axis / np.linalg.norm(axis)
    A, D = inv_right_jacobian_derivative(phi)
    if theta < np.pi:  # pin.log3 may flip φ at exactly π
        np.testing.assert_allclose(A, pin.Jlog3(pin.exp3(phi)), atol=1e-13)
    np.testing.assert_allclose(A, inv_right_jacobian(phi), atol=0)
    fd = np.stack([(inv_right_jacobian(phi + 1e-6 * d) - inv_right_jacobian(phi - 1e-6 * d))
                   / 2e-6 for d in np.eye(3)])
    np.testing.assert_allclose(D, fd, atol=2e-9)
    # the series and the closed form meet at the switch
    below, above = log_coefficients(0.3 - 1e-12), log_coefficients(0.3 + 1e-12)
    np.testing.assert_allclose(below, above, rtol=1e-10)


def test_conventions_of_pinocchio_log3_jacobian(rng):
    """Jlog3 is the right (body) one; its transpose is the left (world) one."""
    rot, d = pin.exp3(rng.standard_normal(3)), 1e-7 * rng.standard_normal(3)
    np.testing.assert_allclose(pin.log3(rot @ pin.exp3(d)) - pin.log3(rot),
                               pin.Jlog3(rot) @ d, atol=1e-13)
    np.testing.assert_allclose(pin.log3(pin.exp3(d) @ rot) - pin.log3(rot),
                               pin.Jlog3(rot).T @ d, atol=1e-13)


@pytest.mark.parametrize("gap", [1e-2, 1e-4])
def test_orientation_derivatives_near_pi(gap, rng):
    """A rotation error of π − gap, turning at ω_d about a fixed world axis: every row holds
    with a step small enough that the perturbed error stays below π."""
    arm = robot("panda")
    task = OrientationTask(arm)
    q = arm.random_configuration(rng)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    rot_d = pin.exp3((np.pi - gap) * axis) @ task.measure(q)
    w = rng.standard_normal(3) * 0.3

    def target_at(t):
        return OrientationTarget(pin.exp3(t * w) @ rot_d, w, np.zeros(3))

    v, qdd = rng.standard_normal(arm.nv), rng.standard_normal(arm.nv)
    assert abs(np.linalg.norm(task.evaluate(q, v, target_at(0.0)).e) - (np.pi - gap)) < 1e-9
    pairs = task_derivative_pairs(task, q, v, qdd, target_at, rng.standard_normal(3) * 10,
                                  h=gap * 1e-3)
    for key, (analytic, reference) in pairs.items():
        assert _close(analytic, reference, 1e-5), (key, np.abs(analytic - reference).max())
        assert not _close(1.01 * analytic, reference, 1e-5), key


def _minimum_jerk(t, T=2.0):
    tau = t / T
    return (tau**3 * (10 - 15 * tau + 6 * tau**2), 30 * tau**2 * (1 - tau) ** 2 / T,
            60 * tau * (1 - 3 * tau + 2 * tau**2) / T**2)


@pytest.mark.parametrize("angle", [0.7, 3.0])
def test_slerp_rates_match_time_differences(angle, rng):
    r0 = pin.exp3(rng.standard_normal(3))
    axis = rng.standard_normal(3)
    r1 = r0 @ pin.exp3(angle * axis / np.linalg.norm(axis))
    assert np.allclose(slerp(r0, r1, 0.0)[0], r0) and np.allclose(slerp(r0, r1, 1.0)[0], r1)
    h = 1e-5
    for t in (0.3, 0.9, 1.7):  # not 1.0: s̈ = 0 at the middle
        rot, w, dw = slerp(r0, r1, *_minimum_jerk(t))
        plus, minus = slerp(r0, r1, *_minimum_jerk(t + h)), slerp(r0, r1, *_minimum_jerk(t - h))
        w_fd = pin.log3(plus[0] @ minus[0].T) / (2 * h)  # world-frame: left increments
        assert _close(w, w_fd, 1e-7) and not _close(1.01 * w, w_fd, 1e-7)
        dw_fd = (plus[1] - minus[1]) / (2 * h)
        assert _close(dw, dw_fd, 1e-7) and not _close(1.01 * dw, dw_fd, 1e-7)


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_interpolated_targets_rates_and_ends(kind, rng):
    arm = robot("panda")
    task = make_task(kind, arm)
    q0, q1 = arm.random_configuration(rng), arm.random_configuration(rng)
    start, end = task.hold(q0), task.hold(q1)
    assert np.abs(task.error(q0, task.interpolate(start, end, 0.0))).max() < 1e-12
    assert np.abs(task.error(q1, task.interpolate(start, end, 1.0))).max() < 1e-12
    h, t = 1e-5, 0.8
    mid = task.interpolate(start, end, *_minimum_jerk(t))
    # the error of a fixed q along the path changes at the rate ė = target part of ė (v = 0)
    e_fd = (task.error(q0, task.interpolate(start, end, *_minimum_jerk(t + h)))
            - task.error(q0, task.interpolate(start, end, *_minimum_jerk(t - h)))) / (2 * h)
    edot = task.evaluate(q0, np.zeros(arm.nv), mid).edot
    assert _close(edot, e_fd, 1e-7) and not _close(1.01 * edot, e_fd, 1e-7)
    ed_fd = (task.evaluate(q0, np.zeros(arm.nv),
                           task.interpolate(start, end, *_minimum_jerk(t + h))).edot
             - task.evaluate(q0, np.zeros(arm.nv),
                             task.interpolate(start, end, *_minimum_jerk(t - h))).edot) / (2 * h)
    bias = task.evaluate(q0, np.zeros(arm.nv), mid).bias
    assert _close(bias, ed_fd, 1e-6) and not _close(1.01 * bias, ed_fd, 1e-6)


def test_axes_labels_units_and_weights():
    arm = robot("panda")
    pose = PoseTask(arm, "z, rx ry", scale=0.2)
    assert pose.labels == ("z", "rx", "ry") and pose.units == ("m", "rad", "rad")
    np.testing.assert_array_equal(pose.weights, [1.0, 0.2, 0.2])
    assert OrientationTask(arm, "zx").labels == ("rx", "rz")
    assert PoseTask(arm).m == 6 and PositionTask(arm, "yx").labels == ("x", "y")
    lin, rot = split_axes("xyzrz", 7)
    assert lin.tolist() == [0, 1, 2] and rot.tolist() == [2]
    for bad in ("", "xx", "w", "rq", "x y rx rx"):
        with pytest.raises(AxesError):
            split_axes(bad, 7)
    with pytest.raises(AxesError, match="at most 3"):
        PoseTask(robot("planar-3dof"))
    with pytest.raises(AxesError, match="did you mean 'pose'"):
        make_task("poses", arm)


def test_verify_task_rows_pass_on_kinova_pose():
    arm = robot("kinova")
    rows = verify_task(PoseTask(arm), arm, samples=2)
    assert len(rows) == 6 and all(row.ok for row in rows), rows


def test_the_error_is_in_world_axes(rng):
    """e = log(R_d Rᵀ): a target turned by θ about a world axis gives e = θ · axis, and a
    tool turned about the world z only leaves rx and ry at zero ("point down, any yaw")."""
    arm = robot("panda")
    task = OrientationTask(arm)
    q = arm.random_configuration(rng)
    rot = task.measure(q)
    axis = rng.standard_normal(3)
    axis *= 0.4 / np.linalg.norm(axis)
    np.testing.assert_allclose(task.error(q, OrientationTarget.fixed(pin.exp3(axis) @ rot)),
                               axis, atol=1e-12)
    tilt = OrientationTask(arm, "rx ry")
    yawed = OrientationTarget.fixed(pin.exp3(np.array([0.0, 0.0, 0.7])) @ rot)
    np.testing.assert_allclose(tilt.error(q, yawed), 0.0, atol=1e-12)
    assert np.abs(task.error(q, yawed)[2] - 0.7) < 1e-12
