"""The registry of built-in robots and the loader's options."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import BUILTINS, DATA, robot

from ocr.exceptions import RobotError, URDFError
from ocr.kinematics import TaskKinematics
from ocr.robots import ROBOTS, load_robot


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_defaults_are_sensible(name):
    spec = ROBOTS[name]
    arm = robot(name)
    assert arm.nv == spec.dof and arm.frame == spec.frame and arm.axes == spec.axes
    assert arm.m <= arm.nv
    assert np.all(np.isfinite(arm.effort_limit)) and np.all(arm.effort_limit > 0)
    model = arm.model
    # Home inside the joint limits (bounded joints only: continuous ones store cos/sin).
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == joint.nv:
            i = joint.idx_q
            assert model.lowerPositionLimit[i] - 1e-9 <= arm.q_home[i] \
                <= model.upperPositionLimit[i] + 1e-9, model.names[j]
    # Home is not singular for the task.
    sigma = np.linalg.svd(TaskKinematics(arm).jacobian(arm.q_home), compute_uv=False)
    assert sigma.min() > 1e-2


def test_locked_joints_are_removed_and_fixed_at_their_value():
    from ocr.robots.urdf_limits import URDFWarning

    with pytest.warns(URDFWarning, match="mimics"):  # the free fingers: said, not ignored
        free = load_robot("panda", lock={})
    locked = robot("panda")
    assert (free.nv, locked.nv) == (9, 7) and set(locked.locked) == {
        "panda_finger_joint1", "panda_finger_joint2"}
    q_free = np.concatenate([locked.q_home, [0.0, 0.0]])
    x_free = TaskKinematics(free).position(q_free)
    np.testing.assert_allclose(TaskKinematics(locked).position(locked.q_home), x_free,
                               atol=1e-12)


def test_locking_at_a_value_moves_the_child_like_the_joint():
    """Lock the paper arm's elbow at 30°: the tip is where the free arm puts it at (q1, 30°)."""
    locked = load_robot("paper-arm", lock={"joint2": np.radians(30.0)}, axes="x")
    free = robot("paper-arm")
    q1 = 0.4
    np.testing.assert_allclose(
        TaskKinematics(locked).full_position(np.array([q1])),
        TaskKinematics(free).full_position(np.array([q1, np.radians(30.0)])), atol=1e-12)


def test_gravity_option():
    arm = load_robot("paper-arm", gravity=(0.0, 0.0, 0.0))
    g = pin.computeGeneralizedGravity(arm.model, arm.model.createData(), arm.q_home)
    np.testing.assert_allclose(g, 0.0)
    with pytest.raises(RobotError, match="gravity"):
        load_robot("paper-arm", gravity=(0.0, float("nan"), 0.0))


def test_ur3_is_not_the_ur5():
    assert robot("ur3").model.inertias[2].mass != robot("ur5").model.inertias[2].mass


def test_raw_urdf_defaults_frame_and_axes():
    arm = load_robot(str(DATA / "mixed_joints.urdf"))
    assert arm.frame == "tool" and arm.axes == "xyz"
    planar = load_robot(str(DATA.parent.parent / "robots" / "planar_3dof.urdf"))
    assert planar.frame == "tip" and planar.axes == "xz"  # y never moves


def test_unsupported_joint_type_asks_to_lock(tmp_path):
    text = (DATA / "mixed_joints.urdf").read_text().replace(
        '<joint name="j_side" type="revolute">', '<joint name="j_side" type="floating">')
    path = tmp_path / "floating.urdf"
    path.write_text(text)
    with pytest.raises(URDFError, match="j_side"):
        load_robot(str(path))


def test_visual_geometry_loads_for_bundled_and_meshed_arms():
    assert robot("paper-arm").visual_model().ngeoms >= 3
    assert robot("panda").visual_model().ngeoms >= 8


def test_relative_mesh_paths_resolve_against_the_urdf_folder(tmp_path, monkeypatch):
    """A URDF next to its meshes/ folder draws them wherever the command is run from."""
    import struct

    (tmp_path / "meshes").mkdir()
    triangle = struct.pack("<12fH", 0, 0, 1, 0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0)
    (tmp_path / "meshes" / "link.stl").write_bytes(b"\0" * 80 + struct.pack("<I", 1) + triangle)
    text = (DATA / "mixed_joints.urdf").read_text().replace(
        '<link name="l2">',
        '<link name="l2"><visual><geometry><mesh filename="meshes/link.stl"/></geometry>'
        '</visual>')
    (tmp_path / "arm.urdf").write_text(text)
    monkeypatch.chdir(DATA)  # somewhere else
    arm = load_robot(str(tmp_path / "arm.urdf"))
    geoms = arm.visual_model().geometryObjects
    assert any(g.meshPath.endswith("meshes/link.stl") for g in geoms)


@pytest.mark.parametrize("n", [1, 2, 5, 12])
def test_generated_planar_arms(n):
    """``planar-N``: N uniform links of the paper arm's total length, made in memory."""
    arm = load_robot(f"planar-{n}")
    assert arm.nv == n and arm.urdf_path is None and arm.frame == "tip"
    assert arm.axes == ("xz" if n >= 2 else "x")
    stretched = TaskKinematics(arm).full_position(np.zeros(n))
    np.testing.assert_allclose(stretched, [0.305, 0.0, 0.0], atol=1e-12)


def test_generated_names_outside_the_family_are_unknown():
    from ocr.exceptions import UnknownRobotError

    for name in ("planar-0", "planar-x", "planar-999"):
        with pytest.raises(UnknownRobotError):
            load_robot(name)
