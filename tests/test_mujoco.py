"""MuJoCo as the plant: cross-engine dynamics, closed loops on both engines, limits, the state
map and the install hint. Real MuJoCo, no mocks; it comes with the ``dev`` extra, so a missing
MuJoCo fails these tests unless OCR_NO_MUJOCO is set."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

if os.environ.get("OCR_NO_MUJOCO"):
    pytest.importorskip("mujoco")

import mujoco  # noqa: E402
from conftest import DATA, REPO, robot  # noqa: E402

from ocr.checks.engines import compare_engines, verify_engines  # noqa: E402
from ocr.control import CartesianPID, OnlineOptimalController  # noqa: E402
from ocr.control.defaults import (  # noqa: E402
    default_joint_damping,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.exceptions import ConfigError, DivergenceError, URDFError  # noqa: E402
from ocr.kinematics import TaskKinematics  # noqa: E402
from ocr.sim import Friction, Mismatch, Plant, make_trajectory, scale_masses, simulate  # noqa: E402
from ocr.sim.mujoco_model import INSTALL_HINT, StateMap, build_mujoco_model  # noqa: E402
from ocr.sim.mujoco_plant import MujocoPlant  # noqa: E402

ARMS = ("paper-arm", "planar-3dof", "planar-7", "panda", "ur3", "ur5", "ur10", "kinova", "z1",
        "so100", "xarm7", "talos_arm", "double_pendulum")
MIXED = str(DATA / "mixed_joints.urdf")  # continuous, prismatic, a branch, a tilted axis


@pytest.mark.parametrize("name", [*ARMS, MIXED])
def test_mass_matrix_bias_and_forward_dynamics_match_pinocchio(name):
    cmp = compare_engines(robot(name), states=8, seed=1)
    assert cmp.ok, cmp
    assert max(cmp.mass_matrix, cmp.bias, cmp.forward_dynamics) < 1e-9
    assert all(row.ok for row in verify_engines(robot(name)))


def test_engine_check_detects_a_wrong_model():
    arm = robot("panda")
    heavier = arm.with_model(scale_masses(arm.model, 1.01))  # Pinocchio's side changes only
    cmp = compare_engines(heavier, states=3)
    assert not cmp.ok and cmp.mass_matrix > 1e-3
    assert not all(row.ok for row in cmp.checks())


@pytest.mark.parametrize("name", ["kinova", "panda", "talos_arm", MIXED])
def test_state_map_round_trips_and_places_the_bodies(name, rng):
    arm = robot(name)
    mj_model, smap = build_mujoco_model(arm, joint_limits=False)
    mj_data, data = mujoco.MjData(mj_model), arm.model.createData()
    for _ in range(5):
        q = arm.random_configuration(rng, 4.0)
        v = rng.uniform(-3, 3, arm.nv)
        qpos, qvel = smap.to_mujoco(q, v)
        q2, v2 = smap.from_mujoco(qpos, qvel)
        np.testing.assert_allclose(q2, q, atol=1e-14)
        np.testing.assert_array_equal(v2, v)
        mj_data.qpos[:] = qpos
        mujoco.mj_kinematics(mj_model, mj_data)
        pin.forwardKinematics(arm.model, data, q)
        for k, j in enumerate(range(1, arm.model.njoints)):
            body = mj_model.jnt_bodyid[smap.joint_ids[k]]
            np.testing.assert_allclose(mj_data.xpos[body], data.oMi[j].translation, atol=1e-12)
            np.testing.assert_allclose(mj_data.xmat[body].reshape(3, 3), data.oMi[j].rotation,
                                       atol=1e-12)
    assert smap.circle.sum() == {"kinova": 3, MIXED: 1}.get(name, 0)


def _loop(plant, arm, controller="pid", duration=2.0):
    kin = TaskKinematics(arm)
    trajectory = make_trajectory({"type": "circle", "radius": 0.03}, arm.m,
                                 kin.position(arm.q_home))
    damping = default_joint_damping(arm)
    if controller == "pid":
        ctrl = CartesianPID(arm, default_pid_gains(arm), joint_damping=damping)
    else:
        ctrl = OnlineOptimalController(arm, default_pid_gains(arm), default_optimal_gains(arm),
                                       joint_damping=damping)
    res = simulate(plant, ctrl, trajectory, duration, arm.q_home, task_position=kin.position)
    err = res.true_error[res.t > duration / 2]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1)))), res


@pytest.mark.parametrize(("name", "controller"),
                         [("paper-arm", "oc"), ("panda", "pid"), ("kinova", "oc")])
def test_same_closed_loop_on_both_engines_without_limits(name, controller):
    arm = robot(name)
    ours, res = _loop(Plant(arm.model), arm, controller)
    theirs, res_mj = _loop(MujocoPlant(arm, joint_limits=False), arm, controller)
    assert abs(theirs - ours) <= 1e-3 * ours, (ours, theirs)
    np.testing.assert_allclose(res_mj.q, res.q, atol=1e-6)


def test_mismatch_friction_and_urdf_damping_like_for_like():
    arm = robot("panda")
    mismatch = Mismatch(mass=0.2, inertia=0.2, com=0.2, seed=3)
    plant = MujocoPlant(arm, mismatch=mismatch, joint_limits=False, urdf_damping=True,
                        friction=Friction(viscous=0.2))
    assert plant.model is not arm.model
    ours, _ = _loop(Plant(mismatch.apply(arm.model), friction=Friction(viscous=0.2),
                          urdf_damping=True), arm, duration=1.0)
    theirs, _ = _loop(plant, arm, duration=1.0)
    nominal, _ = _loop(Plant(arm.model), arm, duration=1.0)
    assert abs(theirs - ours) <= 1e-6 * ours
    assert abs(nominal - ours) > 1e-3 * ours  # the options change the loop
    # Coulomb friction is held per substep in MuJoCo (inside RK4 in ours): close, not equal.
    coulomb = Friction(coulomb=2.0, v_eps=1e-2)
    ours, _ = _loop(Plant(arm.model, friction=coulomb), arm, duration=1.0)
    theirs, _ = _loop(MujocoPlant(arm, joint_limits=False, friction=coulomb), arm, duration=1.0)
    assert abs(theirs - ours) <= 1e-2 * ours  # measured 0.7 %
    assert abs(nominal - ours) > 0.1 * ours  # friction matters here (50 %)


def test_urdf_damping_off_leaves_our_plant_bit_identical(rng):
    arm = robot("panda")
    q, v, tau = arm.q_home, rng.uniform(-1, 1, arm.nv), rng.uniform(-5, 5, arm.nv)
    plain = Plant(arm.model).step(q, v, tau, 1e-3)
    off = Plant(arm.model, urdf_damping=False).step(q, v, tau, 1e-3)
    on = Plant(arm.model, urdf_damping=True).step(q, v, tau, 1e-3)
    for a, b in zip(plain, off, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(plain[1], on[1])


def test_limits_hold_within_the_constraint_softness():
    arm = robot("panda")
    lower, upper = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    _, free = _loop(Plant(arm.model), arm)
    assert np.max(np.maximum(free.q - upper, lower - free.q)) > 0.3  # it does fold through
    plant = MujocoPlant(arm)
    pushes = []
    step = plant.step

    def recording_step(q, v, tau, dt):
        out = step(q, v, tau, dt)
        pushes.append(plant.mj_data.qacc_smooth[plant.state_map.mj_v])
        return out

    plant.step = recording_step
    _, res = _loop(plant, arm)
    past = np.maximum(res.q - upper, lower - res.q)
    assert np.any(past > 0)  # the limits are reached
    push = np.abs(np.vstack([pushes[:1], pushes]))
    near = past > -0.05
    softness = plant.limit_softness(np.where(near, push, 0.0).max(axis=0),
                                    np.where(past > 0, np.abs(res.v), 0.0).max(axis=0))
    assert np.all(past.max(axis=0) <= 1.5 * softness), (past.max(axis=0), softness)
    assert past.max() < 0.02


def test_continuous_joints_and_options_are_validated():
    arm = robot("kinova")
    plant = MujocoPlant(arm)
    assert not plant.mj_model.jnt_limited[plant.state_map.joint_ids[plant.state_map.circle]].any()
    assert plant.mj_model.jnt_limited[plant.state_map.joint_ids[~plant.state_map.circle]].all()
    with pytest.raises(ConfigError, match="integrator"):
        MujocoPlant(arm, integrator="leapfrog")
    with pytest.raises(ConfigError, match="substeps"):
        MujocoPlant(arm, substeps=0)
    with pytest.raises(ConfigError, match="mismatch"):
        MujocoPlant(arm, mismatch=0.1)


def test_runaway_is_a_divergence_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT there
    arm = robot("paper-arm")
    plant = MujocoPlant(arm, joint_limits=False)
    with pytest.raises(DivergenceError, match="non-finite torque"):
        plant.step(arm.q_home, np.zeros(arm.nv), np.array([np.nan, 0.0]), 1e-3)
    with pytest.raises(DivergenceError, match="MuJoCo"):  # not a silent reset to q = 0
        plant.step(arm.q_home, np.zeros(arm.nv), np.array([1e300, 0.0]), 1e-3)


def test_invalid_inertia_is_refused_not_balanced():
    arm = robot("paper-arm")
    bad = dataclasses.replace(arm, urdf_text=arm.urdf_text.replace('ixx="0.0001684"',
                                                                   'ixx="0.05"'))
    with pytest.raises(URDFError, match="MuJoCo could not compile"):
        MujocoPlant(bad)


def test_missing_mujoco_gives_the_install_hint():
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from ocr.robots import load_robot\n"
            "from ocr.sim.mujoco_plant import MujocoPlant\n"
            "from ocr.checks.engines import mujoco_available\n"
            "from ocr.exceptions import OcrError\n"
            "assert not mujoco_available()\n"
            "try:\n    MujocoPlant(load_robot('paper-arm'))\n"
            "except OcrError as exc:\n    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == INSTALL_HINT


def test_state_map_permutes_joints_both_ways(rng):
    # Two engines may order a branched tree differently: a synthetic permutation round-trips.
    smap = StateMap(pin_q=np.array([0, 2, 3]), pin_v=np.array([0, 1, 2]),
                    mj_q=np.array([2, 0, 1]), mj_v=np.array([2, 0, 1]),
                    circle=np.array([True, False, False]), joint_ids=np.array([2, 0, 1]),
                    nq=4, identity=False)
    angle = 2.5
    q, v = np.array([np.cos(angle), np.sin(angle), 0.3, -0.2]), np.array([1.0, 2.0, 3.0])
    qpos, qvel = smap.to_mujoco(q, v)
    np.testing.assert_allclose(qpos, [0.3, -0.2, angle])
    np.testing.assert_array_equal(qvel, [2.0, 3.0, 1.0])
    np.testing.assert_array_equal(smap.torque_to_mujoco(v), qvel)
    back = smap.from_mujoco(qpos, qvel)
    np.testing.assert_allclose(back[0], q, atol=1e-15)
    np.testing.assert_array_equal(back[1], v)
    mj_matrix = np.arange(9.0).reshape(3, 3)
    pin_matrix = smap.matrix_from_mujoco(mj_matrix)
    assert pin_matrix[0, 1] == mj_matrix[2, 0] and pin_matrix[2, 2] == mj_matrix[1, 1]
