"""URDF generator for n-link planar arms moving in the vertical world x-z plane.

The generated arm hangs from ``base_link`` at the world origin. Every joint ``jointK`` is revolute
about the world axis ``0 -1 0``, so a positive angle turns link K from +x toward +z (up, since
Pinocchio's default gravity is -z). Angles are measured from the horizontal +x axis, relative to the
previous link, exactly as in Section 4 of the paper (its y axis is our z axis). Each link ``linkK``
extends along its local +x; a fixed ``tip_joint`` at the end of the last link carries the massless
link ``tip``, so Pinocchio creates a frame named ``tip`` at the end effector.

Only the Python standard library is used (``xml.etree.ElementTree``).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "PAPER_ARM_LINKS",
    "PLANAR_3DOF_LINKS",
    "PlanarLink",
    "planar_arm_urdf",
    "uniform_planar_links",
    "write_planar_arm",
]

# Ratio ixx / iyy for the moment of inertia about the link's own long axis. A slender link has a
# small but positive one; with izz = iyy the triangle inequalities hold and the tensor is
# positive definite.
_AXIAL_INERTIA_RATIO = 1e-2

_LINK_RGBA = ("0.75 0.77 0.80 1", "0.30 0.45 0.70 1")  # alternating aluminium / blue
_JOINT_RGBA = "0.15 0.15 0.15 1"
_BASE_RGBA = "0.40 0.40 0.40 1"


@dataclass(frozen=True)
class PlanarLink:
    """Geometric and inertial parameters of one link of a planar arm.

    Attributes:
        length: Joint-to-joint length of the link [m].
        mass: Mass of the link [kg].
        com: Distance from the link's joint to its centre of mass, along the link [m].
        inertia: Moment of inertia about the centre of mass, about the joint axis
            (the planar one, the paper's I_i) [kg m^2].
        radius: Half-thickness of the drawn link [m]; visual only.
    """

    length: float  # [m]
    mass: float  # [kg]
    com: float  # [m], distance joint->centre of mass along the link
    inertia: float  # [kg m^2] about the centre of mass, about the joint axis
    radius: float = 0.01  # [m] visual only


# The paper's Table 2 (two-dof arm of Section 4).
PAPER_ARM_LINKS: tuple[PlanarLink, ...] = (
    PlanarLink(length=0.175, mass=0.7, com=0.144, inertia=16.84e-3),
    PlanarLink(length=0.130, mass=0.6, com=0.108, inertia=8.40e-3),
)


def _scaled_link(ref: PlanarLink, length: float) -> PlanarLink:
    """Scales a reference link to a new length at the same cross-section (see PLANAR_3DOF_LINKS)."""
    s = length / ref.length
    return PlanarLink(
        length=length, mass=ref.mass * s, com=ref.com * s, inertia=ref.inertia * s**3
    )


# A redundant 3-link arm with the paper arm's total length (0.305 m) and construction.
# Scaling rule, from the paper's links (9.525 mm aluminium plate plus a motor at the far end):
#   * same cross-section, so the mass per length equals that of the reference link
#     (which lumps bar, motor and fittings): m = (m_ref / l_ref) * l;
#   * geometrically similar mass distribution along the link: com / l = com_ref / l_ref and the
#     radius of gyration about the com is proportional to l, so
#     I / (m l^2) = I_ref / (m_ref l_ref^2), i.e. I = I_ref * (l / l_ref)^3.
# Links 1 and 2 each carry the next joint's motor, like the paper's link 1, and take its ratios
# (4.0 kg/m, com/l = 0.823, I/(m l^2) = 0.786); link 3 carries the tool, like the paper's link 2
# (4.615 kg/m, com/l = 0.831, I/(m l^2) = 0.828). Resulting values:
#   l = 0.120, 0.100, 0.085 m;  m = 0.480, 0.400, 0.3923 kg (total 1.272 kg, paper arm 1.3 kg);
#   com = 0.09874, 0.08229, 0.07062 m;  I = 5.430e-3, 3.142e-3, 2.348e-3 kg m^2.
PLANAR_3DOF_LINKS: tuple[PlanarLink, ...] = (
    _scaled_link(PAPER_ARM_LINKS[0], 0.120),
    _scaled_link(PAPER_ARM_LINKS[0], 0.100),
    _scaled_link(PAPER_ARM_LINKS[1], 0.085),
)


def uniform_planar_links(
    n: int, total_length: float = 0.305, total_mass: float = 1.3
) -> list[PlanarLink]:
    """Makes n identical slender aluminium-bar links, e.g. for scaling benchmarks.

    Args:
        n: Number of links (>= 1).
        total_length: Sum of the link lengths [m].
        total_mass: Sum of the link masses [kg].

    Returns:
        n links of length total_length / n [m] and mass total_mass / n [kg], each with its centre
        of mass at the middle and the slender-bar inertia m l^2 / 12 [kg m^2] about it.

    Raises:
        ValueError: If n < 1 or a total is not positive and finite.
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    for label, value in (("total_length", total_length), ("total_mass", total_mass)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label} must be positive and finite, got {value!r}")
    n = int(n)
    length = total_length / n
    mass = total_mass / n
    link = PlanarLink(length=length, mass=mass, com=length / 2, inertia=mass * length**2 / 12)
    return [link] * n


def _f(value: float) -> str:
    """Formats a float so that it parses back to exactly the same value."""
    return repr(float(value))


def _xyz(x: float, y: float = 0.0, z: float = 0.0) -> str:
    return f"{_f(x)} {_f(y)} {_f(z)}"


def _validate(links: Sequence[PlanarLink], effort: float, velocity: float, lower: float,
              upper: float) -> None:
    if len(links) == 0:
        raise ValueError("a planar arm needs at least one link")
    for k, link in enumerate(links, start=1):
        if not isinstance(link, PlanarLink):
            raise ValueError(f"link {k} is not a PlanarLink: {link!r}")
        for label in ("length", "mass", "inertia", "radius"):
            value = getattr(link, label)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"link {k}: {label} must be positive and finite, got {value!r}")
        if not math.isfinite(link.com):
            raise ValueError(f"link {k}: com must be finite, got {link.com!r}")
    for label, value in (("effort", effort), ("velocity", velocity)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label} must be positive and finite, got {value!r}")
    if not (math.isfinite(lower) and math.isfinite(upper) and lower < upper):
        raise ValueError(f"need finite lower < upper, got lower={lower!r}, upper={upper!r}")


def _visual(parent: ET.Element, xyz: str, rpy: str, shape: str, dims: dict[str, str],
            material: str, rgba: str) -> None:
    visual = ET.SubElement(parent, "visual")
    ET.SubElement(visual, "origin", xyz=xyz, rpy=rpy)
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, shape, dims)
    mat = ET.SubElement(visual, "material", name=material)
    ET.SubElement(mat, "color", rgba=rgba)


def _joint_visual(parent: ET.Element, x: float, radius: float) -> None:
    """A short cylinder along the joint axis (world y), centred at local (x, 0, 0)."""
    _visual(parent, _xyz(x), f"{_f(math.pi / 2)} 0.0 0.0", "cylinder",
            {"radius": _f(1.5 * radius), "length": _f(3.0 * radius)}, "joint", _JOINT_RGBA)


def planar_arm_urdf(
    links: Sequence[PlanarLink],
    name: str = "planar_arm",
    effort: float = 3.5,
    velocity: float = 15.0,
    lower: float = -math.pi,
    upper: float = math.pi,
    *,
    comment: str | None = None,
) -> str:
    """Builds the URDF text of a planar arm in the vertical world x-z plane.

    Args:
        links: Link parameters, from the base outward (at least one).
        name: Robot name.
        effort: Torque limit of every joint [N m].
        velocity: Speed limit of every joint [rad/s].
        lower: Lower position limit of every joint [rad].
        upper: Upper position limit of every joint [rad].
        comment: Optional text of an XML comment put before the ``<robot>`` element.

    Returns:
        The URDF document as a string (ending with a newline).

    Raises:
        ValueError: For no links, a non-positive length, mass, inertia or radius, non-positive
            limits, lower >= upper, or a comment that XML cannot hold.
    """
    _validate(links, effort, velocity, lower, upper)
    if comment is not None and ("--" in comment or comment.endswith("-")):
        raise ValueError("an XML comment may not contain '--' or end with '-'")

    robot = ET.Element("robot", name=name)
    base = ET.SubElement(robot, "link", name="base_link")
    r0 = links[0].radius
    _visual(base, _xyz(0.0, 0.0, 0.0), "0.0 0.0 0.0", "box",
            {"size": _xyz(4 * r0, 4 * r0, 4 * r0)}, "base", _BASE_RGBA)

    parent, offset = "base_link", 0.0
    for k, link in enumerate(links, start=1):
        joint = ET.SubElement(robot, "joint", name=f"joint{k}", type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"link{k}")
        ET.SubElement(joint, "origin", xyz=_xyz(offset), rpy="0.0 0.0 0.0")
        ET.SubElement(joint, "axis", xyz="0 -1 0")
        ET.SubElement(joint, "limit", effort=_f(effort), velocity=_f(velocity),
                      lower=_f(lower), upper=_f(upper))

        body = ET.SubElement(robot, "link", name=f"link{k}")
        inertial = ET.SubElement(body, "inertial")
        ET.SubElement(inertial, "origin", xyz=_xyz(link.com), rpy="0.0 0.0 0.0")
        ET.SubElement(inertial, "mass", value=_f(link.mass))
        ET.SubElement(inertial, "inertia", ixx=_f(_AXIAL_INERTIA_RATIO * link.inertia),
                      ixy="0.0", ixz="0.0", iyy=_f(link.inertia), iyz="0.0",
                      izz=_f(link.inertia))
        _visual(body, _xyz(link.length / 2), "0.0 0.0 0.0", "box",
                {"size": _xyz(link.length, 2 * link.radius, 2 * link.radius)},
                f"link_colour{(k - 1) % 2}", _LINK_RGBA[(k - 1) % 2])
        _joint_visual(body, 0.0, link.radius)
        parent, offset = f"link{k}", link.length

    last = links[-1]
    tip_joint = ET.SubElement(robot, "joint", name="tip_joint", type="fixed")
    ET.SubElement(tip_joint, "parent", link=parent)
    ET.SubElement(tip_joint, "child", link="tip")
    ET.SubElement(tip_joint, "origin", xyz=_xyz(offset), rpy="0.0 0.0 0.0")
    tip = ET.SubElement(robot, "link", name="tip")
    _visual(tip, _xyz(0.0), "0.0 0.0 0.0", "sphere", {"radius": _f(1.2 * last.radius)},
            "tip", _JOINT_RGBA)

    ET.indent(robot, space="  ")
    header = '<?xml version="1.0"?>\n'
    if comment is not None:
        header += f"<!-- {comment} -->\n"
    return header + ET.tostring(robot, encoding="unicode") + "\n"


def write_planar_arm(
    path: str | os.PathLike[str],
    links: Sequence[PlanarLink],
    name: str = "planar_arm",
    overwrite: bool = False,
    *,
    effort: float = 3.5,
    velocity: float = 15.0,
    lower: float = -math.pi,
    upper: float = math.pi,
    comment: str | None = None,
) -> Path:
    """Writes the URDF of a planar arm to a file.

    Args:
        path: Destination file.
        links: Link parameters, from the base outward.
        name: Robot name.
        overwrite: Replace an existing file if True.
        effort: Torque limit of every joint [N m].
        velocity: Speed limit of every joint [rad/s].
        lower: Lower position limit of every joint [rad].
        upper: Upper position limit of every joint [rad].
        comment: Optional header XML comment.

    Returns:
        The path written.

    Raises:
        FileExistsError: If the file exists and overwrite is False.
        ValueError: For invalid parameters (see planar_arm_urdf).
    """
    text = planar_arm_urdf(links, name=name, effort=effort, velocity=velocity, lower=lower,
                           upper=upper, comment=comment)
    target = Path(path)
    with open(target, "w" if overwrite else "x", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return target
