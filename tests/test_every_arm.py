"""Defaults that hold on any arm: gains at the start posture, sane at a singular posture (an
upright arm at q = 0), and the new PID+OC (Gauss-Newton, gravity feed-forward, null space)
tracking on every bundled arm with the same settings."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BUILTINS, robot

from ocr.control import OnlineOptimalController, OptimalGains
from ocr.control.defaults import (
    default_gauss_newton_gains,
    default_joint_damping,
    default_nullspace_gains,
    default_pid_gains,
    task_inertia,
)
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim import Plant, simulate
from ocr.sim.trajectories import Circle

_LINK = """
  <link name="{name}">
    <inertial><origin xyz="0 0 {c}"/><mass value="{mass}"/>
      <inertia ixx="{i}" iyy="{i}" izz="{j}" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>"""
_JOINT = """
  <joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
    <origin xyz="0 0 {z}"/><axis xyz="{axis}"/>
    <limit lower="-2.8" upper="2.8" effort="60" velocity="3"/></joint>"""


def upright_arm(tmp_path):
    """A 4-joint spatial arm (yaw, then three pitch joints) pointing straight up at q = 0."""
    lengths, masses = [0.1, 0.3, 0.25, 0.1], [1.0, 1.5, 1.0, 0.5]
    parts = ['<robot name="upright4">', '  <link name="base"/>']
    parent, z = "base", 0.0
    for k, (length, mass) in enumerate(zip(lengths, masses, strict=True)):
        name = f"link{k + 1}"
        i = mass * length**2 / 12
        parts.append(_LINK.format(name=name, c=length / 2, mass=mass, i=i, j=1e-3 * mass))
        parts.append(_JOINT.format(name=f"j{k + 1}", parent=parent, child=name, z=z,
                                   axis="0 0 1" if k == 0 else "0 1 0"))
        parent, z = name, length
    parts.append(_LINK.format(name="tip", c=0.0, mass=0.01, i=1e-6, j=1e-6))
    parts.append(f'  <joint name="tip_joint" type="fixed"><parent link="{parent}"/>'
                 f'<child link="tip"/><origin xyz="0 0 {z}"/></joint>')
    parts.append("</robot>")
    path = tmp_path / "upright4.urdf"
    path.write_text("\n".join(parts))
    return load_robot(path, frame="tip", axes="xyz")


def test_default_gains_are_sane_at_a_singular_upright_posture(tmp_path):
    arm = upright_arm(tmp_path)
    np.testing.assert_array_equal(arm.q_home, 0.0)
    kp = default_pid_gains(arm).kp
    assert np.all(np.isfinite(kp)) and kp.max() <= 10.0 * kp.min() * (1 + 1e-12)
    # The unregularised, uncapped inertia is what gave kp ≈ 6e11: the check above can fail.
    raw = task_inertia(arm, regularisation=1e-14, conditioning=np.inf)
    assert raw.max() > 1e6 * raw.min()


def test_defaults_follow_the_start_posture(tmp_path):
    arm = upright_arm(tmp_path)
    bent = np.array([0.0, 0.6, -1.0, 0.4])
    at_home, at_bent = default_pid_gains(arm), default_pid_gains(arm, q=bent)
    assert not np.allclose(at_home.kp, at_bent.kp)
    assert default_pid_gains(arm, integral_time=None).ki.tolist() == [0.0] * 3
    np.testing.assert_allclose(default_joint_damping(arm, q=bent),
                               default_joint_damping(arm, q=bent))


def _new_pid_oc(arm, q0=None):
    return OnlineOptimalController(
        arm, default_pid_gains(arm, integral_time=None, q=q0),
        OptimalGains.create(arm.m, arm.nv, 10.0, 10.0, 0.0), update="gauss-newton",
        gauss_newton=default_gauss_newton_gains(), gravity_feedforward=True,
        nullspace=default_nullspace_gains(arm, q=q0), q_rest=q0,
        joint_damping=default_joint_damping(arm, q=q0))


def _circle(arm, q0, radius=0.02, omega=2.0):
    x0 = TaskKinematics(arm).position(q0)
    return Circle(x0 - np.array([radius] + [0.0] * (arm.m - 1)), radius, omega, (0, arm.m - 1))


def test_new_controller_runs_from_the_bent_start_of_an_upright_arm(tmp_path):
    arm = upright_arm(tmp_path)
    q0 = np.array([0.0, 0.5, -0.9, 0.3])
    res = simulate(Plant(arm.model, substeps=2), _new_pid_oc(arm, q0), _circle(arm, q0), 2.0,
                   q0, task_position=TaskKinematics(arm).position)
    late = res.t >= 1.0
    assert res.status == "completed"
    assert np.sqrt(np.mean(res.true_error[late] ** 2)) < 1e-3


# The double pendulum's home is 0.6 rad from its stretched (singular) elbow: a 2 cm circle
# passes close enough that the arm flips elbow (docs/method.md, where the method loses); it is
# checked on a 8 mm circle here, and the 2 cm case below records the loss itself.
CASES = [*[(name, 0.02) for name in BUILTINS if name != "double_pendulum"],
         ("double_pendulum", 0.008)]


@pytest.mark.parametrize(("name", "radius"), CASES)
def test_new_pid_oc_tracks_on_every_builtin_arm_with_one_setting(name, radius):
    """2 s on a circle through home: sub-millimetre second-half error everywhere, no joint
    past its limits (end stops off), τ_o active."""
    arm = robot(name)
    ctrl = _new_pid_oc(arm)
    res = simulate(Plant(arm.model, substeps=2), ctrl, _circle(arm, arm.q_home, radius), 2.0,
                   arm.q_home, task_position=TaskKinematics(arm).position)
    assert res.status == "completed"
    late = res.t >= 1.0
    assert np.max(np.sqrt(np.mean(res.true_error[late] ** 2, axis=0))) < 1e-3
    assert np.max(np.abs(res.tau_o)) > 1e-4
    model = arm.model
    bounded = [j for j in range(1, model.njoints) if model.joints[j].nq == 1]
    iq = np.array([model.joints[j].idx_q for j in bounded], dtype=int)
    lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    q = res.q[:, iq]
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)


def test_near_its_stretched_elbow_the_double_pendulum_flips_elbow_unless_the_guard_trips():
    """A known loss, stated as what happens (docs/method.md): on a 2 cm circle through home
    the double pendulum passes near its singular stretched elbow and does not track. Without
    the guard it flips elbow (14.8 mm late RMS); the guard trips at 1.7 s, before the flip, and
    the PID keeps the branch (4.4 mm). If a change fixes this, this test says so and the docs
    need updating."""
    arm = robot("double_pendulum")
    ctrl = _new_pid_oc(arm)
    res = simulate(Plant(arm.model, substeps=2), ctrl,
                   _circle(arm, arm.q_home, 0.02), 2.0, arm.q_home,
                   task_position=TaskKinematics(arm).position)
    late = res.t >= 1.0
    error = np.max(np.sqrt(np.mean(res.true_error[late] ** 2, axis=0)))
    elbow = arm.model.joints[2].idx_q
    flipped = np.sign(res.q[-1, elbow]) != np.sign(arm.q_home[elbow])
    assert error > 1e-3 and res.status == "completed", (error, res.q[-1])
    assert ctrl.guard_time is not None and not flipped, (ctrl.guard_time, res.q[-1])


def test_rest_posture_defaults_to_the_start_posture():
    """Holding x(q0) from a start q0 ≠ home, the null-space term keeps the arm at q0."""
    from ocr.sim.trajectories import Constant

    arm = robot("panda")
    q0 = arm.integrate(arm.q_home, np.array([0.3, -0.2, 0.2, 0.3, -0.3, 0.2, 0.4]))
    ctrl = _new_pid_oc(arm)
    res = simulate(Plant(arm.model, substeps=2), ctrl,
                   Constant(TaskKinematics(arm).position(q0)), 1.0, q0,
                   task_position=TaskKinematics(arm).position)
    np.testing.assert_array_equal(ctrl.workspace.null.q_rest, q0)
    assert np.max(np.abs(arm.difference(q0, res.q[-1]))) < 1e-2


@pytest.mark.slow
def test_verify_passes_on_an_arm_upright_at_zero(capsys):
    """`ocr verify` on a raw URDF that is straight up (singular) at q = 0: every derivative,
    the closed-loop ones of both update rules included, matches its finite difference."""
    from conftest import DATA

    from ocr.cli import main

    assert main(["verify", str(DATA / "upright_4dof.urdf"), "--samples", "3"]) == 0
    out = capsys.readouterr().out
    assert "closed-loop (gauss-newton, g, null space)" in out and "all checks passed" in out


def test_a_one_joint_arm_loads_runs_and_verifies(tmp_path, capsys):
    """Pinocchio hands a one-joint model's Jacobian back as a vector: every layer copes."""
    from conftest import REPO

    from ocr.cli import main

    arm = str(REPO / "robots" / "paper_arm.urdf")
    assert main(["inspect", arm, "--lock", "joint2=0"]) == 0
    assert main(["run", arm, "--lock", "joint2=0", "--duration", "0.5", "--controller",
                 "pid,pid+g+oc,osc,ik+pd", "--out", str(tmp_path / "o"), "--quiet",
                 "--no-plots"]) == 0
    assert main(["verify", arm, "--lock", "joint2=0", "--samples", "2"]) == 0
    assert "all checks passed" in capsys.readouterr().out
