"""URDF text of a drawn random arm (:class:`~ocr.robots.random_draw.ArmGeometry`).

Numbers are written with ``repr`` (they were rounded when drawn), in a fixed element and
attribute order, so that the same arm gives the same bytes everywhere. Links are ``base_link``,
``link1`` ... ``linkN`` and the massless ``tool``; joints ``joint1`` ... ``jointN`` and the fixed
``tool_joint``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from ocr.exceptions import RobotError
from ocr.robots.random_draw import ArmGeometry, JointDraw
from ocr.robots.random_params import frame_with_z, rnd, rpy_of

__all__ = ["geometry_urdf"]

_LINK_RGBA = ("0.75 0.77 0.80 1", "0.85 0.45 0.20 1")
_JOINT_RGBA = "0.15 0.15 0.15 1"


def _f(value: float) -> str:
    return repr(float(value) + 0.0)


def _v(values: Sequence[float]) -> str:
    return " ".join(_f(v) for v in values)


def _visual(parent: ET.Element, xyz: Sequence[float], rpy: Sequence[float], shape: str,
            dims: dict[str, str], material: str, rgba: str) -> None:
    visual = ET.SubElement(parent, "visual")
    ET.SubElement(visual, "origin", xyz=_v(xyz), rpy=_v(rpy))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, shape, dims)
    mat = ET.SubElement(visual, "material", name=material)
    ET.SubElement(mat, "color", rgba=rgba)


def _shape_dims(shape: str, size: Sequence[float]) -> dict[str, str]:
    if shape == "cylinder":
        return {"radius": _f(size[0]), "length": _f(size[1])}
    return {"size": _v(size)}


def _link_visuals(link: ET.Element, joint: JointDraw, k: int) -> None:
    """The body, and the joint as a short dark cylinder (a slim box if prismatic) on its axis."""
    body = joint.body
    _visual(link, body.com, body.rpy, body.shape, _shape_dims(body.shape, body.size),
            f"link_colour{(k - 1) % 2}", _LINK_RGBA[(k - 1) % 2])
    axis_rpy = tuple(rnd(a) for a in rpy_of(frame_with_z(np.array(joint.axis))))
    r = body.size[0] if body.shape == "cylinder" else min(body.size[:2]) / 2
    if joint.kind == "prismatic":
        shape, dims = "box", {"size": _v((rnd(1.6 * r), rnd(1.6 * r), rnd(4 * r)))}
    else:
        shape, dims = "cylinder", {"radius": _f(rnd(1.3 * r)), "length": _f(rnd(2.6 * r))}
    _visual(link, (0.0, 0.0, 0.0), axis_rpy, shape, dims, "joint", _JOINT_RGBA)


def geometry_urdf(arm: ArmGeometry, efforts: Sequence[float], name: str,
                  comment: str | None = None, *, visuals: bool = True) -> str:
    """The URDF document of a drawn arm.

    Args:
        arm: The drawn geometry.
        efforts: Effort limit of each joint [N m or N], rounded by the caller.
        name: Robot name.
        comment: Optional text of an XML comment before ``<robot>``.
        visuals: Draw the links (off: kinematics and inertia only, faster to build).

    Returns:
        The URDF text, ending with a newline.

    Raises:
        RobotError: the comment holds ``--`` or ends with ``-`` (XML cannot hold it).
    """
    robot = ET.Element("robot", name=name)
    base = ET.SubElement(robot, "link", name="base_link")
    height = arm.joints[0].xyz[2]
    if visuals:
        _visual(base, (0.0, 0.0, rnd(height / 2)), (0.0, 0.0, 0.0), "cylinder",
                {"radius": _f(arm.base_radius), "length": _f(height)}, "base", "0.4 0.4 0.4 1")
    parent = "base_link"
    for k, (joint, effort) in enumerate(zip(arm.joints, efforts, strict=True), start=1):
        element = ET.SubElement(robot, "joint", name=f"joint{k}", type=joint.kind)
        ET.SubElement(element, "parent", link=parent)
        ET.SubElement(element, "child", link=f"link{k}")
        ET.SubElement(element, "origin", xyz=_v(joint.xyz), rpy=_v(joint.rpy))
        ET.SubElement(element, "axis", xyz=_v(joint.axis))
        limit = {"effort": _f(effort), "velocity": _f(joint.velocity)}
        if joint.lower is not None and joint.upper is not None:
            limit = {"lower": _f(joint.lower), "upper": _f(joint.upper), **limit}
        ET.SubElement(element, "limit", limit)

        body = joint.body
        link = ET.SubElement(robot, "link", name=f"link{k}")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz=_v(body.com), rpy="0.0 0.0 0.0")
        ET.SubElement(inertial, "mass", value=_f(body.mass))
        ixx, ixy, ixz, iyy, iyz, izz = body.inertia
        ET.SubElement(inertial, "inertia", ixx=_f(ixx), ixy=_f(ixy), ixz=_f(ixz), iyy=_f(iyy),
                      iyz=_f(iyz), izz=_f(izz))
        if visuals:
            _link_visuals(link, joint, k)
        parent = f"link{k}"

    tool_joint = ET.SubElement(robot, "joint", name="tool_joint", type="fixed")
    ET.SubElement(tool_joint, "parent", link=parent)
    ET.SubElement(tool_joint, "child", link="tool")
    ET.SubElement(tool_joint, "origin", xyz=_v(arm.tool_xyz), rpy=_v(arm.tool_rpy))
    tool = ET.SubElement(robot, "link", name="tool")
    if visuals:
        _visual(tool, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "sphere",
                {"radius": _f(rnd(max(0.6 * arm.joints[-1].body.size[0], 0.01)))}, "tool",
                _JOINT_RGBA)

    ET.indent(robot, space="  ")
    header = '<?xml version="1.0"?>\n'
    if comment is not None:
        if "--" in comment or comment.endswith("-"):
            raise RobotError("an XML comment may not contain '--' or end with '-'")
        header += f"<!-- {comment} -->\n"
    return header + ET.tostring(robot, encoding="unicode") + "\n"

