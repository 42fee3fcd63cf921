"""Validate a URDF before Pinocchio loads it, with one-line errors that say how to fix the file.

Parsed with :mod:`defusedxml` (entity bombs and external entities refused), at most
:data:`MAX_URDF_BYTES`. Checked: XML syntax, ``<robot>`` root, unique names, existing links, one
tree (one root, no cycle, no link with two parents), a revolute/continuous/prismatic joint and no
floating/planar one, finite well-formed numbers everywhere, non-zero axes on movable joints, and
(as urdfdom requires) a ``<limit>`` with ``effort``/``velocity`` (>= 0) on revolute/prismatic
joints, with ``lower <= upper``. Mass/inertia rule (Pinocchio merges fixed-joined links):

* A link may lack ``<inertial>`` (a massless frame); an ``<inertial>`` needs ``<mass>`` and all six
  ``<inertia>`` entries; a negative mass is refused on any link.
* A *moving body* is the child link of a movable joint plus every link fixed to it. Each of its
  links must have a positive semi-definite inertia (smallest eigenvalue ``>= -1e-9`` x largest
  magnitude; zero mass or zero inertia, i.e. a point mass, is fine), its total mass must be
  ``> 0``, and its combined inertia about its centre of mass (link inertias rotated into one frame
  plus parallel-axis terms) must be positive definite (smallest eigenvalue ``> 1e-9`` x largest).
  Links of the fixed base body never move: only their mass sign is checked.

Also (:mod:`ocr.robots.urdf_limits`): at most 256 movable joints (``OCR_MAX_JOINTS``), the text
decoded per its byte-order mark or XML declaration, and a warning for an inertia violating the
triangle inequality.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Container
from dataclasses import dataclass
from pathlib import Path

import defusedxml
import defusedxml.ElementTree as DET
import numpy as np
import pinocchio as pin

from ocr.exceptions import URDFError
from ocr.robots.urdf_limits import check_size, decode_urdf, warn_impossible_inertia
from ocr.safe_paths import read_regular

__all__ = ["MAX_URDF_BYTES", "MOVABLE_TYPES", "UrdfJoint", "UrdfLink", "UrdfSummary",
           "check_urdf_file", "check_urdf_text"]

MAX_URDF_BYTES = 50 * 1024 * 1024
MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_NUMERIC: dict[str, dict[str, int]] = {  # element tag -> {numeric attribute: number of values}
    "origin": {"xyz": 3, "rpy": 3}, "axis": {"xyz": 3}, "mass": {"value": 1}, "color": {"rgba": 4},
    "inertia": dict.fromkeys(_INERTIA, 1), "mesh": {"scale": 3}, "box": {"size": 3},
    "limit": dict.fromkeys(("lower", "upper", "effort", "velocity"), 1),
    "dynamics": {"damping": 1, "friction": 1}, "mimic": {"multiplier": 1, "offset": 1},
    "cylinder": {"radius": 1, "length": 1}, "sphere": {"radius": 1}}
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


@dataclass(frozen=True)
class UrdfJoint:
    """A ``<joint>``: limits are ``None`` where the file gives none."""
    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None


@dataclass(frozen=True)
class UrdfLink:
    """A ``<link>``; ``inertia`` is (ixx, ixy, ixz, iyy, iyz, izz); both ``None`` if massless."""
    name: str
    mass: float | None
    inertia: tuple[float, float, float, float, float, float] | None


@dataclass(frozen=True)
class UrdfSummary:
    """A validated URDF: links and joints in document order, movable joint names, root link."""
    name: str
    links: tuple[UrdfLink, ...]
    joints: tuple[UrdfJoint, ...]
    movable_joints: tuple[str, ...]
    root: str


def _err(src: str, msg: str) -> URDFError:
    return URDFError(" ".join(f"{src}: {msg}".splitlines()))


def _require(ok: object, src: str, msg: str) -> None:
    if not ok:
        raise _err(src, msg)


def _scan(el: ET.Element, owner: str, src: str) -> None:
    """Check that all known numeric attributes in the subtree of ``el`` are finite numbers."""
    for sub in el.iter():
        for attr, count in _NUMERIC.get(sub.tag, {}).items():
            if (text := sub.get(attr)) is None:
                continue
            tokens = text.split()
            bad = ("a malformed number" if not all(_NUMBER.fullmatch(t) or _NONFINITE.fullmatch(t)
                                                   for t in tokens) else
                   "NaN or infinite numbers" if not all(math.isfinite(float(t)) for t in tokens)
                   else f"{len(tokens)} numbers, not {count}" if len(tokens) != count else "")
            _require(not bad, src, f"{owner} <{sub.tag} {attr}={text!r}> has {bad}; write {count} "
                                   "finite decimal number(s) separated by spaces")


def _vals(el: ET.Element | None, attr: str, default: tuple[float, ...]) -> tuple[float, ...]:
    return default if el is None or (t := el.get(attr)) is None else tuple(map(float, t.split()))


def _pose(o: ET.Element | None) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation of an ``<origin>`` (URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    return pin.rpy.rpyToMatrix(*_vals(o, "rpy", (0.0,) * 3)), np.array(_vals(o, "xyz", (0.0,) * 3))


def _named(el: ET.Element, kind: str, index: int, seen: Container[str], src: str) -> str:
    name = el.get("name", "")
    _require(name, src, f"<{kind}> number {index} has no name; add name=\"...\" to it")
    _require(name not in seen, src, f"two <{kind}>s are named {name!r}; rename one of them")
    return name


def _parse(data: str | bytes, src: str) -> ET.Element:
    _require(data.strip(), src, "is empty; check the file is a complete URDF (fully written?)")
    try:
        root = DET.fromstring(data)
    except defusedxml.DefusedXmlException as exc:
        raise _err(src, f"declares XML entities, refused for safety ({type(exc).__name__}); "
                        "remove the <!DOCTYPE>/<!ENTITY> declarations") from None
    except (ET.ParseError, ValueError, LookupError) as exc:  # LookupError: unknown encoding
        (line, col), reason = getattr(exc, "position", (1, 0)), str(exc).split(":")[0]
        raise _err(src, f"is not well-formed XML ({reason} at line {line}, column {col}); it may "
                        "be truncated or not a URDF: check the file is a complete URDF") from None
    _require(root.tag == "robot", src, f"root is <{root.tag}>, not <robot>; check it is a URDF")
    _require(not any(str(e.tag).startswith("{") and "xacro" in str(e.tag) for e in root.iter()),
             src, "contains xacro elements; expand it first: xacro in.xacro > out.urdf")
    return root


def _links(root: ET.Element, src: str) -> dict[str, tuple[UrdfLink, ET.Element | None]]:
    links: dict[str, tuple[UrdfLink, ET.Element | None]] = {}
    for i, el in enumerate(root.findall("link"), 1):
        name = _named(el, "link", i, links, src)
        _scan(el, owner := f"link {name!r}", src)
        inertial, mass, inertia = el.find("inertial"), None, None
        if inertial is not None:
            m_el, i_el = inertial.find("mass"), inertial.find("inertia")
            _require(m_el is not None and i_el is not None and m_el.get("value") and all(
                i_el.get(k) for k in _INERTIA), src, f"{owner} has an incomplete <inertial>; give "
                "it <mass value> and <inertia ixx ixy ixz iyy iyz izz>, or drop it if massless")
            mass = float(m_el.get("value", ""))  # type: ignore[union-attr]
            inertia = tuple(float(i_el.get(k, "")) for k in _INERTIA)  # type: ignore[union-attr]
            _require(mass >= 0, src, f"{owner} has negative mass {mass:g}; give it a positive "
                                     "<mass value=...>")
        links[name] = (UrdfLink(name, mass, inertia), inertial)  # type: ignore[arg-type]
    return links


def _joint(el: ET.Element, i: int, seen: set[str], links: dict, src: str) -> UrdfJoint:
    seen.add(name := _named(el, "joint", i, seen, src))
    owner, jtype = f"joint {name!r}", el.get("type")
    _require(jtype not in ("floating", "planar"), src, f"{owner} is {jtype}, which a fixed-base "
             "arm does not support; lock the joint (type=\"fixed\") or remove it")
    _require(jtype in (*MOVABLE_TYPES, "fixed"), src, f"{owner} has type {jtype!r}; use revolute, "
             "continuous, prismatic or fixed")
    _scan(el, owner, src)
    ends = [None if (ref := el.find(e)) is None else ref.get("link") for e in ("parent", "child")]
    for end, link in zip(("parent", "child"), ends, strict=True):
        _require(link in links, src, f"{owner} names {end} link {link!r}, which does not exist; "
                                     f"fix the <{end} link=...> of that joint")
    axis = _vals(el.find("axis"), "xyz", (1.0, 0.0, 0.0))
    _require(jtype not in MOVABLE_TYPES or math.hypot(*axis) >= 1e-6, src,
             f"{owner} has a zero axis {axis}; give it a unit <axis xyz=...>")
    lim, bounded = el.find("limit"), jtype in ("revolute", "prismatic")
    _require(lim is not None or not bounded, src, f"{owner} is {jtype} but has no <limit>; add "
                                                  "<limit lower upper effort velocity>")
    lo, hi, eff, vel = (None if lim is None or (v := lim.get(k)) is None else float(v)
                        for k in ("lower", "upper", "effort", "velocity"))
    _require(lim is None or None not in (eff, vel), src, f"{owner} <limit> lacks effort=... or "
                                                        "velocity=...; add both")
    _require(min(eff or 0.0, vel or 0.0) >= 0, src, f"{owner} has a negative effort or velocity "
                                                    "limit; make them >= 0")
    _require(not bounded or (lo or 0.0) <= (hi or 0.0), src, f"{owner} has lower limit "
             f"{lo or 0.0:g} > upper limit {hi or 0.0:g}; fix the <limit lower upper>")
    parent, child = (str(end) for end in ends)  # (both exist: checked above)
    return UrdfJoint(name, jtype, parent, child, axis, lo, hi, eff, vel)  # type: ignore[arg-type]


def _tree(links: list[str], joints: tuple[UrdfJoint, ...], origins: dict, src: str) -> tuple:
    """Check the links form one tree; return its root and, per body (named by its movable joint,
    ``None`` for the base), its links with their rotation and position in the body frame."""
    parent_of: dict[str, UrdfJoint] = {}
    children: dict[str, list[UrdfJoint]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j)
        _require(j.child not in parent_of, src, f"link {j.child!r} is the child of joints "
                 f"{parent_of.get(j.child, j).name!r} and {j.name!r}; remove one or re-parent it")
        parent_of[j.child] = j
    roots = [name for name in links if name not in parent_of]
    place: dict[str, tuple[str | None, np.ndarray, np.ndarray]]
    place, stack = {root: (None, np.eye(3), np.zeros(3)) for root in roots}, list(roots)
    while stack:
        body, rot, pos = place[here := stack.pop()]
        for j in (j for j in children.get(here, ()) if j.child not in place):
            r_j, p_j = _pose(origins[j.name])
            place[j.child] = ((body, rot @ r_j, rot @ p_j + pos) if j.type == "fixed" else
                              (j.name, np.eye(3), np.zeros(3)))
            stack.append(j.child)
    if loose := [name for name in links if name not in place]:
        cycle, link = [], loose[0]
        while parent_of[link].name not in cycle:
            cycle.append(parent_of[link].name)
            link = parent_of[link].parent
        raise _err(src, f"joints {', '.join(map(repr, cycle))} form a cycle; a URDF must be a "
                        "tree: remove or re-parent one of them")
    _require(len(roots) == 1, src, f"has {len(roots)} root links ({', '.join(map(repr, roots))})"
                                   "; connect them with joints or remove the unused ones")
    bodies: dict[str | None, list] = {}
    for name, (body, rot, pos) in place.items():
        bodies.setdefault(body, []).append((name, rot, pos))
    return roots[0], bodies


def _check_body(joint: UrdfJoint, members: list, links: dict, src: str) -> None:
    """Apply the mass/inertia rule of the module docstring to the body moved by ``joint``."""
    parts, names = [], ", ".join(repr(name) for name, _, _ in members)
    for name, rot, pos in members:
        if (link := links[name][0]).mass is None:
            continue
        inertia = np.array(link.inertia)[[[0, 1, 2], [1, 3, 4], [2, 4, 5]]]  # symmetric 3x3
        eig = np.linalg.eigvalsh(inertia)
        _require(eig[0] >= -1e-9 * np.abs(eig).max(), src, f"link {name!r} has an inertia matrix "
                 f"that is not positive semi-definite (eigenvalues {eig.tolist()}); fix its "
                 "<inertia ixx=... izz=...> (check signs and units)")
        r_i, p_i = _pose(links[name][1].find("origin"))
        parts.append((link.mass, rot @ r_i @ inertia @ (rot @ r_i).T, rot @ p_i + pos))
    total = sum(m for m, _, _ in parts)
    _require(total > 0, src, f"the body moved by joint {joint.name!r} (links {names}) has no "
             f"mass; give link {joint.child!r} a positive <mass value=...> in an <inertial>")
    com = sum(m * c for m, _, c in parts) / total
    body = sum(i + m * (np.dot(c - com, c - com) * np.eye(3) - np.outer(c - com, c - com))
               for m, i, c in parts)
    eig = np.linalg.eigvalsh(body)
    _require(eig[-1] > 0 and eig[0] > 1e-9 * eig[-1], src, f"the body moved by joint "
             f"{joint.name!r} (links {names}) has mass {total:g} but an inertia that is not "
             f"positive definite (eigenvalues {eig.tolist()}); give link {joint.child!r} a "
             "positive definite <inertia>")


def check_urdf_text(text: str | bytes, source: str = "<string>") -> UrdfSummary:
    """Validate URDF text.

    Args:
        text: The URDF document (``bytes`` lets the XML declaration choose the encoding).
        source: Name used at the start of error messages, e.g. the file path.

    Returns:
        A summary of the robot's links, joints, movable joints and root link.

    Raises:
        URDFError: With a one-line message if the document breaks any rule of this module.
    """
    root = _parse(text, source)
    check_size(root, source)  # before any per-link work (and before Pinocchio)
    seen: set[str] = set()
    links, elements = _links(root, source), root.findall("joint")
    joints = tuple(_joint(el, i, seen, links, source) for i, el in enumerate(elements, 1))
    movable = tuple(j.name for j in joints if j.type in MOVABLE_TYPES)
    _require(movable, source, "has no movable joint (revolute, continuous or prismatic); an arm "
                              "needs at least one: check the joint types")
    origins = {j.name: el.find("origin") for j, el in zip(joints, elements, strict=True)}
    base, bodies = _tree(list(links), joints, origins, source)
    for joint in (j for j in joints if j.type in MOVABLE_TYPES):
        _check_body(joint, bodies[joint.name], links, source)
    warn_impossible_inertia((link for link, _ in links.values()), source)
    return UrdfSummary(root.get("name", ""), tuple(link for link, _ in links.values()), joints,
                       movable, base)


def check_urdf_file(path: str | os.PathLike[str]) -> UrdfSummary:
    """Read and validate a URDF file of at most :data:`MAX_URDF_BYTES`.

    Args:
        path: Path of the ``.urdf`` file.

    Returns:
        The summary returned by :func:`check_urdf_text`.

    Raises:
        URDFError: If the file is missing, a directory, unreadable, too large or invalid.
    """
    file = Path(path)
    _require(not file.is_dir(), str(file), "is a directory; pass the path of the .urdf inside it")
    try:  # a FIFO or device is refused before it can block
        data = read_regular(file, "URDF", URDFError, limit=MAX_URDF_BYTES)
    except OSError as exc:  # missing file, no permission, ...
        raise _err(str(file), f"cannot be read ({exc.strerror}); check the path and the file's "
                              "permissions") from None
    _require(len(data) <= MAX_URDF_BYTES, str(file), f"is larger than {MAX_URDF_BYTES >> 20} MB; "
                                                     "check the file is a URDF")
    return check_urdf_text(decode_urdf(data, str(file)), str(file))
