"""Tests for :mod:`ocr.robots.urdf_check`: every bad URDF gets a one-line, telling URDFError."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import ocr.robots.urdf_check as urdf_check
from ocr.exceptions import OcrError, URDFError
from ocr.robots.urdf_check import UrdfJoint, UrdfSummary, check_urdf_file, check_urdf_text

INERTIA_UPPER = '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.002"/>'
ELBOW_AXIS = '<axis xyz="0 1 0"/>'
ELBOW_LIMIT = '<limit lower="-2.5" upper="2.5" effort="5" velocity="3"/>'
FORE_INERTIAL = """<inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.0004"/>
    </inertial>"""
TOOL_LINK = '<link name="tool"/>'
TOOL_JOINT = """<joint name="tool_joint" type="fixed">
    <parent link="fore"/>
    <child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>"""

ARM = f"""<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="upper">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="1.0"/>
      {INERTIA_UPPER}
    </inertial>
    <visual><geometry><cylinder radius="0.03" length="0.4"/></geometry></visual>
  </link>
  <link name="fore">
    {FORE_INERTIAL}
  </link>
  {TOOL_LINK}
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/>
    <child link="fore"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    {ELBOW_AXIS}
    {ELBOW_LIMIT}
    <dynamics damping="0.1" friction="0.0"/>
  </joint>
  {TOOL_JOINT}
</robot>
"""

ROBOTS = ["panda", "ur3", "ur5", "ur10", "kinova", pytest.param("z1", marks=pytest.mark.slow),
          "so100", "xarm7", "talos_arm",
          "double_pendulum"]


def write(tmp_path: Path, text: str | bytes, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def edit(old: str, new: str, text: str = ARM) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def refuse(tmp_path: Path, text: str | bytes, *words: str) -> str:
    """Assert the file is refused with a one-line message containing every word."""
    with pytest.raises(URDFError) as info:
        check_urdf_file(write(tmp_path, text))
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    assert message.startswith(str(tmp_path / "robot.urdf") + ": "), message
    for word in words:
        assert word.lower() in message.lower(), (word, message)
    return message


def test_valid_arm_summary(tmp_path: Path) -> None:
    summary = check_urdf_file(write(tmp_path, ARM))
    assert isinstance(summary, UrdfSummary)
    assert summary.name == "arm"
    assert summary.root == "base"
    assert summary.movable_joints == ("shoulder", "elbow")
    assert [link.name for link in summary.links] == ["base", "upper", "fore", "tool"]
    assert summary.links[0].mass is None and summary.links[0].inertia is None
    assert summary.links[1].mass == 1.0
    assert summary.links[1].inertia == (0.02, 0.0, 0.0, 0.02, 0.0, 0.002)
    elbow = summary.joints[1]
    assert elbow == UrdfJoint("elbow", "revolute", "upper", "fore", (0.0, 1.0, 0.0), -2.5, 2.5,
                              5.0, 3.0)
    tool = summary.joints[2]
    assert (tool.type, tool.axis, tool.lower, tool.effort) == ("fixed", (1.0, 0.0, 0.0), None, None)
    with pytest.raises(AttributeError):
        summary.root = "x"  # type: ignore[misc]


def test_text_api_and_source_prefix() -> None:
    assert check_urdf_text(ARM).movable_joints == ("shoulder", "elbow")
    assert check_urdf_text(ARM.encode()).root == "base"
    with pytest.raises(URDFError, match=r"^<string>: "):
        check_urdf_text("")
    with pytest.raises(URDFError, match=r"^my\.urdf: "):
        check_urdf_text("<robot", source="my.urdf")


def test_errors_are_ocr_errors() -> None:
    with pytest.raises(OcrError):
        check_urdf_text("not xml")


@pytest.mark.parametrize("name", ROBOTS)
def test_example_robot_data_arms_pass(name: str) -> None:
    erd = pytest.importorskip("example_robot_data")
    _robot, _q0, urdf_path, _srdf_path = erd.load_full(name)
    summary = check_urdf_file(urdf_path)
    assert summary.movable_joints
    assert len(summary.links) == len(summary.joints) + 1


# ---- file level -------------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(URDFError) as info:
        check_urdf_file(tmp_path / "nope.urdf")
    message = str(info.value)
    assert len(message.splitlines()) == 1 and "nope.urdf" in message and "path" in message


def test_directory(tmp_path: Path) -> None:
    with pytest.raises(URDFError, match="directory"):
        check_urdf_file(tmp_path)


def test_too_large(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(urdf_check, "MAX_URDF_BYTES", 100)
    refuse(tmp_path, ARM, "larger than")


@pytest.mark.parametrize("text", ["", "   \n\t\n", b""])
def test_empty_file(tmp_path: Path, text: str | bytes) -> None:
    refuse(tmp_path, text, "empty")


@pytest.mark.parametrize("text", [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "hello world\n",
                                  "solid cube\n  facet normal 0 0 1\n"])
def test_not_xml(tmp_path: Path, text: str | bytes) -> None:
    refuse(tmp_path, text, "XML", "URDF")


def test_truncated_file_gives_line_and_column(tmp_path: Path) -> None:
    message = refuse(tmp_path, ARM[: len(ARM) // 2], "truncated", "line", "column")
    assert f"line {ARM[: len(ARM) // 2].count(chr(10)) + 1}" in message


def test_unknown_encoding(tmp_path: Path) -> None:
    refuse(tmp_path, b'<?xml version="1.0" encoding="klingon"?><robot name="a"/>', "XML")


@pytest.mark.parametrize("text", ['<?xml version="1.0"?><sdf version="1.6"><model/></sdf>',
                                  "<mujoco model='x'/>"])
def test_root_is_not_robot(tmp_path: Path, text: str) -> None:
    refuse(tmp_path, text, "<robot>", "URDF")


def test_unexpanded_xacro(tmp_path: Path) -> None:
    text = edit('<robot name="arm">', '<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                '<xacro:include filename="arm.xacro"/>')
    refuse(tmp_path, text, "xacro")


def test_billion_laughs_is_refused_quickly(tmp_path: Path) -> None:
    lols = "".join(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">' for i in range(1, 10))
    bomb = f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY lol0 "lol">{lols}]><robot name="a">' \
           "&lol9;</robot>"
    start = time.perf_counter()
    refuse(tmp_path, bomb, "entit")
    assert time.perf_counter() - start < 0.5


def test_external_entity_is_refused(tmp_path: Path) -> None:
    xxe = ('<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>'
           '<robot name="&xxe;"/>')
    refuse(tmp_path, xxe, "entit")


# ---- structure --------------------------------------------------------------------------------


def test_missing_parent_link(tmp_path: Path) -> None:
    text = edit('<parent link="upper"/>', '<parent link="uperarm"/>')
    refuse(tmp_path, text, "'elbow'", "'uperarm'", "does not exist", "parent")


def test_missing_child_link(tmp_path: Path) -> None:
    text = edit('<child link="tool"/>', '<child link="tol"/>')
    refuse(tmp_path, text, "'tool_joint'", "'tol'", "child")


def test_joint_without_parent_element(tmp_path: Path) -> None:
    refuse(tmp_path, edit('<parent link="fore"/>', ""), "'tool_joint'", "parent")


def test_duplicate_link(tmp_path: Path) -> None:
    refuse(tmp_path, edit(TOOL_LINK, TOOL_LINK + '<link name="fore"/>'), "'fore'", "rename")


def test_duplicate_joint(tmp_path: Path) -> None:
    refuse(tmp_path, edit('name="tool_joint"', 'name="elbow"'), "'elbow'", "rename")


def test_nameless_link(tmp_path: Path) -> None:
    refuse(tmp_path, edit(TOOL_LINK, "<link/>"), "no name")


def test_link_child_of_two_joints(tmp_path: Path) -> None:
    extra = '<joint name="extra" type="fixed"><parent link="base"/><child link="fore"/></joint>'
    refuse(tmp_path, edit(TOOL_JOINT, TOOL_JOINT + extra), "'fore'", "'extra'", "'elbow'")


def test_cycle_through_root(tmp_path: Path) -> None:
    loop = '<joint name="loop" type="fixed"><parent link="tool"/><child link="base"/></joint>'
    refuse(tmp_path, edit(TOOL_JOINT, TOOL_JOINT + loop), "cycle", "'loop'")


def test_detached_cycle(tmp_path: Path) -> None:
    extra = ('<link name="a"/><link name="b"/>'
             '<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>'
             '<joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>')
    refuse(tmp_path, edit(TOOL_JOINT, TOOL_JOINT + extra), "cycle", "'ab'", "'ba'")


def test_self_loop(tmp_path: Path) -> None:
    extra = '<joint name="self" type="fixed"><parent link="tool"/><child link="tool"/></joint>'
    refuse(tmp_path, edit(TOOL_JOINT, extra), "cycle", "'self'")


def test_two_root_links(tmp_path: Path) -> None:
    refuse(tmp_path, edit(TOOL_LINK, TOOL_LINK + '<link name="stray"/>'), "root", "'stray'")


def test_no_movable_joint(tmp_path: Path) -> None:
    text = ARM.replace('type="revolute"', 'type="fixed"')
    refuse(tmp_path, text, "movable", "revolute")


def test_single_link_robot(tmp_path: Path) -> None:
    refuse(tmp_path, '<robot name="box"><link name="box"/></robot>', "movable")


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_and_planar_joints_are_refused(tmp_path: Path, kind: str) -> None:
    text = edit('name="tool_joint" type="fixed"', f'name="tool_joint" type="{kind}"')
    refuse(tmp_path, text, "'tool_joint'", kind, "lock")


def test_unknown_joint_type(tmp_path: Path) -> None:
    text = edit('<joint name="elbow" type="revolute">', '<joint name="elbow" type="revolut">')
    refuse(tmp_path, text, "'elbow'", "'revolut'")


def test_continuous_joint_needs_no_limit(tmp_path: Path) -> None:
    text = edit('<joint name="elbow" type="revolute">', '<joint name="elbow" type="continuous">')
    summary = check_urdf_file(write(tmp_path, edit(ELBOW_LIMIT, "", text)))
    assert summary.joints[1].type == "continuous" and summary.joints[1].lower is None


# ---- numbers, axes, limits --------------------------------------------------------------------


@pytest.mark.parametrize(("old", "new"), [
    ('xyz="0 0 0.4"', 'xyz="0 nan 0.4"'),                 # joint origin xyz
    ('rpy="0 0 0.5"', 'rpy="0 0 NaN"'),                   # joint origin rpy
    ('xyz="0 0 0.15"', 'xyz="0 0 nan"'),                  # inertial origin
    (ELBOW_AXIS, '<axis xyz="0 NaN 0"/>'),                # axis
    ('<mass value="0.5"/>', '<mass value="nan"/>'),       # mass
    ('izz="0.0004"', 'izz="nan"'),                        # inertia
    ('lower="-2.5"', 'lower="nan"'),                      # limits
    ('upper="2.5"', 'upper="NAN"'),
    ('effort="5"', 'effort="nan"'),
    ('velocity="3"', 'velocity="nan"'),
    ('damping="0.1"', 'damping="nan"'),                   # dynamics
    ('radius="0.03"', 'radius="nan"'),                    # geometry
])
def test_nan_anywhere_is_refused(tmp_path: Path, old: str, new: str) -> None:
    refuse(tmp_path, edit(old, new), "NaN")


@pytest.mark.parametrize("value", ["inf", "-inf", "Infinity", "1e999"])
def test_infinite_numbers_are_refused(tmp_path: Path, value: str) -> None:
    refuse(tmp_path, edit('upper="2.5"', f'upper="{value}"'), "'elbow'", "infinite")


@pytest.mark.parametrize(("old", "new"), [
    ('<mass value="0.5"/>', '<mass value="1.0 abc"/>'),
    ('xyz="0 0 0.4"', 'xyz="0 0 0,4"'),
    ('lower="-2.5"', 'lower="-2.5rad"'),
    ('effort="5"', 'effort="1_000"'),
    ('effort="5"', 'effort=""'),
])
def test_malformed_numbers_are_refused(tmp_path: Path, old: str, new: str) -> None:
    refuse(tmp_path, edit(old, new), "malformed")


@pytest.mark.parametrize("axis", ["0 1", "0 1 0 0"])
def test_wrong_count_of_numbers(tmp_path: Path, axis: str) -> None:
    refuse(tmp_path, edit(ELBOW_AXIS, f'<axis xyz="{axis}"/>'), "'elbow'", "axis", "numbers")


@pytest.mark.parametrize("axis", ["0 0 0", "1e-9 0 0"])
def test_zero_axis_is_refused(tmp_path: Path, axis: str) -> None:
    refuse(tmp_path, edit(ELBOW_AXIS, f'<axis xyz="{axis}"/>'), "'elbow'", "axis")


def test_zero_axis_on_fixed_joint_is_allowed(tmp_path: Path) -> None:
    text = edit('<origin xyz="0 0 0.3" rpy="0 0 0"/>', '<origin xyz="0 0 0.3"/><axis xyz="0 0 0"/>')
    assert check_urdf_file(write(tmp_path, text)).movable_joints == ("shoulder", "elbow")


def test_non_unit_axis_is_allowed(tmp_path: Path) -> None:
    summary = check_urdf_file(write(tmp_path, edit(ELBOW_AXIS, '<axis xyz="0 2 0"/>')))
    assert summary.joints[1].axis == (0.0, 2.0, 0.0)


def test_lower_above_upper(tmp_path: Path) -> None:
    text = edit(ELBOW_LIMIT, '<limit lower="1" upper="-1" effort="5" velocity="3"/>')
    refuse(tmp_path, text, "'elbow'", "lower", "upper")


def test_equal_limits_are_allowed(tmp_path: Path) -> None:
    text = edit(ELBOW_LIMIT, '<limit lower="0" upper="0" effort="0" velocity="0"/>')
    assert check_urdf_file(write(tmp_path, text)).joints[1].upper == 0.0


def test_revolute_without_limit(tmp_path: Path) -> None:
    refuse(tmp_path, edit(ELBOW_LIMIT, ""), "'elbow'", "<limit")


def test_limit_without_effort(tmp_path: Path) -> None:
    refuse(tmp_path, edit(ELBOW_LIMIT, '<limit lower="-1" upper="1" velocity="3"/>'), "effort")


def test_negative_effort(tmp_path: Path) -> None:
    refuse(tmp_path, edit('effort="5"', 'effort="-5"'), "'elbow'", "negative")


# ---- mass and inertia -------------------------------------------------------------------------


def inertial(mass: str, diag: str = "0.001 0.001 0.001", off: str = "0 0 0",
             xyz: str = "0 0 0") -> str:
    (ixx, iyy, izz), (ixy, ixz, iyz) = diag.split(), off.split()
    return (f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/><inertia ixx="{ixx}" '
            f'ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>')


def test_massless_moving_body_is_refused(tmp_path: Path) -> None:
    refuse(tmp_path, edit(FORE_INERTIAL, ""), "'elbow'", "'fore'", "'tool'", "mass")


def test_zero_mass_moving_body_is_refused(tmp_path: Path) -> None:
    refuse(tmp_path, edit(FORE_INERTIAL, inertial("0", "0 0 0")), "'elbow'", "mass")


@pytest.mark.parametrize("where", ["fore", "base"])
def test_negative_mass_is_refused(tmp_path: Path, where: str) -> None:
    text = (edit(FORE_INERTIAL, inertial("-0.5")) if where == "fore" else
            edit('<link name="base"/>', f'<link name="base">{inertial("-1")}</link>'))
    refuse(tmp_path, text, f"'{where}'", "negative mass")


def test_indefinite_inertia_is_refused(tmp_path: Path) -> None:
    refuse(tmp_path, edit(FORE_INERTIAL, inertial("0.5", "0.01 0.01 -0.001")), "'fore'",
           "inertia", "semi-definite")


def test_off_diagonal_inertia_that_breaks_definiteness(tmp_path: Path) -> None:
    refuse(tmp_path, edit(FORE_INERTIAL, inertial("0.5", "0.01 0.01 0.01", "0.02 0 0")), "'fore'",
           "inertia")


@pytest.mark.parametrize("diag", ["0 0 0", "0.01 0.01 0"])
def test_singular_inertia_with_mass_is_refused(tmp_path: Path, diag: str) -> None:
    refuse(tmp_path, edit(FORE_INERTIAL, inertial("0.5", diag)), "'elbow'", "positive definite")


def test_point_masses_must_not_be_collinear(tmp_path: Path) -> None:
    # two point masses on a line: the body inertia is singular about that line
    tool = f'<link name="tool">{inertial("0.2", "0 0 0")}</link>'
    text = edit(TOOL_LINK, tool, edit(FORE_INERTIAL, inertial("0.5", "0 0 0")))
    refuse(tmp_path, text, "'elbow'", "positive definite")


def test_non_collinear_point_masses_make_a_valid_body(tmp_path: Path) -> None:
    # three point masses not on one line: the combined body inertia is positive definite
    tool = (f'<link name="tool">{inertial("0.2", "0 0 0", xyz="0.1 0 0")}</link>'
            f'<link name="sensor">{inertial("0.1", "0 0 0")}</link>')
    text = edit(TOOL_LINK, tool, edit(FORE_INERTIAL, inertial("0.5", "0 0 0")))
    text = edit(TOOL_JOINT, TOOL_JOINT + '<joint name="sensor_joint" type="fixed"><parent '
                'link="fore"/><child link="sensor"/><origin xyz="0 0.1 0" rpy="0.3 0.2 0.1"/>'
                '</joint>', text)
    assert check_urdf_file(write(tmp_path, text)).movable_joints == ("shoulder", "elbow")


def test_massless_frames_fixed_to_a_heavy_link_are_allowed(tmp_path: Path) -> None:
    # like panda_link8 / UR tool0 (mass 0, inertia 0) and TALOS force sensors (point masses)
    text = edit(TOOL_LINK, f'<link name="tool">{inertial("0", "0 0 0")}</link>'
                           f'<link name="sensor">{inertial("0.1", "0 0 0")}</link>')
    text = edit(TOOL_JOINT, TOOL_JOINT + '<joint name="sensor_joint" type="fixed"><parent '
                'link="tool"/><child link="sensor"/></joint>', text)
    summary = check_urdf_file(write(tmp_path, text))
    assert summary.links[-1].mass == 0.1 and summary.links[-1].inertia == (0.0,) * 6


def test_massless_child_with_heavy_fixed_link_is_allowed(tmp_path: Path) -> None:
    # the child link of the movable joint is a massless frame; the mass hangs off a fixed joint
    text = edit(FORE_INERTIAL, "", edit(TOOL_LINK, f'<link name="tool">{inertial("0.5")}</link>'))
    assert check_urdf_file(write(tmp_path, text)).root == "base"


def test_base_link_inertia_is_not_checked(tmp_path: Path) -> None:
    base = f'<link name="base">{inertial("0", "0 0 0")}</link>'
    assert check_urdf_file(write(tmp_path, edit('<link name="base"/>', base))).root == "base"


def test_incomplete_inertial(tmp_path: Path) -> None:
    refuse(tmp_path, edit(INERTIA_UPPER, ""), "'upper'", "<inertial>")
    refuse(tmp_path, edit(' izz="0.002"', "", edit(INERTIA_UPPER, INERTIA_UPPER)), "'upper'",
           "izz")


def test_newline_in_a_name_keeps_the_message_on_one_line(tmp_path: Path) -> None:
    text = edit('<parent link="upper"/>', '<parent link="up&#10;per"/>')
    refuse(tmp_path, text, "'elbow'", "does not exist")
