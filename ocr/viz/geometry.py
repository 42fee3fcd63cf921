"""Pinocchio visual geometry as meshcat objects: primitives, meshes and colours.

Also the fallback for URDFs whose mesh files are missing: the visuals whose files cannot be
found are dropped before Pinocchio builds the geometry, so the rest still draws.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin

from ocr.robots.model import RobotModel

__all__ = ["geometry_without_missing_meshes", "material", "meshcat_shape"]

_MESH_TYPES = {".stl": "StlMeshGeometry", ".obj": "ObjMeshGeometry", ".dae": "DaeMeshGeometry"}
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # Rx(pi/2)


def _colour(rgba) -> tuple[int, float]:
    """A 0xRRGGBB integer and an opacity from an RGBA array in [0, 1]."""
    c = np.clip(np.asarray(rgba, dtype=float).reshape(-1), 0.0, 1.0)
    r, g, b = (int(v) for v in np.round(c[:3] * 255))
    return (r << 16) | (g << 8) | b, float(c[3]) if c.size > 3 else 1.0


def material(mg: Any, rgba: Any) -> Any:
    colour, alpha = _colour(rgba)
    return mg.MeshPhongMaterial(color=colour, opacity=alpha, transparent=alpha < 1.0)


def meshcat_shape(mg: Any, obj: Any, cache: dict | None = None
                  ) -> tuple[object, np.ndarray] | None:
    """A meshcat geometry and its intrinsic transform (4, 4) for a pinocchio GeometryObject.

    Args:
        mg: ``meshcat.geometry``.
        obj: The geometry object.
        cache: Mesh geometries already read, by file (a mesh shared by many visuals is read
            once); None reads every time.
    """
    shape = obj.geometry
    kind = type(shape).__name__
    if kind == "Box":
        return mg.Box((2.0 * np.asarray(shape.halfSide)).tolist()), np.eye(4)
    if kind == "Sphere":
        return mg.Sphere(float(shape.radius)), np.eye(4)
    if kind == "Ellipsoid":
        return mg.Ellipsoid(np.asarray(shape.radii).tolist()), np.eye(4)
    if kind in ("Cylinder", "Capsule"):  # meshcat's cylinder is along y, coal's along z
        height = 2.0 * shape.halfLength + (2.0 * shape.radius if kind == "Capsule" else 0.0)
        return mg.Cylinder(float(height), float(shape.radius)), _Y_TO_Z
    path = Path(obj.meshPath) if obj.meshPath else None
    if path is None or path.suffix.lower() not in _MESH_TYPES or not path.is_file():
        return None
    key = str(path.resolve())
    geometry = None if cache is None else cache.get(key)
    if geometry is None:
        geometry = getattr(mg, _MESH_TYPES[path.suffix.lower()]).from_file(str(path))
        if cache is not None:
            cache[key] = geometry
    return geometry, np.diag(np.append(np.asarray(obj.meshScale, dtype=float), 1.0))


def _resolve_mesh(uri: str, robot: RobotModel) -> bool:
    """Whether a URDF mesh filename points at an existing file."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        return any(Path(d, rest).is_file() for d in robot.package_dirs)
    if uri.startswith("file://"):
        return Path(unquote(urlparse(uri).path)).is_file()
    path = Path(uri)
    if path.is_absolute():
        return path.is_file()
    bases = ([robot.urdf_path.parent] if robot.urdf_path else []) + list(robot.package_dirs)
    return any((Path(b) / path).is_file() for b in bases)


def geometry_without_missing_meshes(robot: RobotModel) -> pin.GeometryModel | None:
    """Visual geometry from the URDF with the visuals whose mesh files are missing removed."""
    root = SafeET.fromstring(robot.urdf_text)
    for drop_all in (False, True):
        for link in root.findall("link"):
            for visual in link.findall("visual"):
                mesh = visual.find("geometry/mesh")
                if mesh is not None and (drop_all or not _resolve_mesh(mesh.get("filename", ""),
                                                                       robot)):
                    link.remove(visual)
        try:
            return pin.buildGeomFromUrdfString(robot.model, ET.tostring(root, encoding="unicode"),
                                               pin.GeometryType.VISUAL,
                                               package_dirs=list(robot.package_dirs))
        except (RuntimeError, ValueError):
            continue
    return None
