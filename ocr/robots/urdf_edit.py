"""Edits of URDF text before Pinocchio parses it: locking joints and resolving mesh folders.

Joints are locked by turning them into fixed joints whose origin absorbs the locked value. This
keeps the kinematic model and the visual geometry consistent (both come from the same text) and
does not depend on frame names being unique, which ``pinocchio.buildReducedModel`` requires.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin

from ocr.exceptions import URDFError
from ocr.robots.urdf_limits import check_lock_values

__all__ = ["absolute_mesh_paths", "lock_joints", "package_dirs_for"]


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(t) for t in (text or default).split()], dtype=float)


def lock_joints(urdf_text: str, locks: Mapping[str, float], source: str = "URDF") -> str:
    """Return URDF text in which each joint of ``locks`` is fixed at the given value.

    Args:
        urdf_text: The URDF document.
        locks: Joint name to locked value [rad for revolute/continuous, m for prismatic].
        source: Name of the document, for error messages.

    Raises:
        URDFError: a joint to lock does not exist or is not a 1-dof joint, or a value is not
            finite.
    """
    if not locks:
        return urdf_text
    check_lock_values(locks, source)
    root = SafeET.fromstring(urdf_text)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, value in locks.items():
        joint = joints.get(name)
        if joint is None:
            movable = [n for n, j in joints.items() if j.get("type") != "fixed"]
            raise URDFError(
                f"{source}: cannot lock joint {name!r}, which does not exist; "
                f"movable joints are {', '.join(movable)}"
            )
        kind = joint.get("type")
        if kind not in ("revolute", "continuous", "prismatic"):
            raise URDFError(
                f"{source}: cannot lock joint {name!r} of type {kind!r}; "
                "only revolute, continuous and prismatic joints can be locked"
            )
        origin = joint.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
        rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
        axis_el = joint.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, "1 0 0")
        axis = axis / np.linalg.norm(axis)
        rotation = pin.rpy.rpyToMatrix(rpy)
        if kind == "prismatic":
            xyz = xyz + rotation @ (value * axis)
        else:
            rotation = rotation @ pin.exp3(value * axis)
            rpy = pin.rpy.matrixToRpy(rotation)
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for child in joint.findall(tag):
                joint.remove(child)
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        origin.set("xyz", " ".join(f"{c:.17g}" for c in xyz))
        origin.set("rpy", " ".join(f"{c:.17g}" for c in rpy))
    return ET.tostring(root, encoding="unicode")


def package_dirs_for(urdf_path: Path) -> tuple[str, ...]:
    """Folders in which ``package://NAME/...`` URIs of a user's URDF are looked up.

    Following the ROS convention, a package is a folder named ``NAME``; we offer every parent
    folder of the URDF file (nearest first), so that ``package://my_arm/meshes/x.stl`` resolves
    when the file sits anywhere inside ``my_arm/``.
    """
    path = urdf_path.resolve()
    return tuple(str(p) for p in path.parents)


def absolute_mesh_paths(urdf_text: str, base_dir: Path) -> str:
    """Return URDF text whose relative mesh file names are made absolute against ``base_dir``.

    Pinocchio parses the (edited) text from a string, so a relative ``meshes/link.stl`` would
    otherwise resolve against the working directory. ``package://`` and ``file://`` URIs and
    absolute paths are left alone.
    """
    root = SafeET.fromstring(urdf_text)
    changed = False
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", str((base_dir / name).resolve()))
            changed = True
    return ET.tostring(root, encoding="unicode") if changed else urdf_text
