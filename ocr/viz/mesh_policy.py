"""Which mesh files a shareable recording may embed.

An HTML recording (``--html``) embeds the mesh files it draws, verbatim, and is meant to be
shared; a URDF from elsewhere may name any local file (absolute, or escaping its folder with
``../``). A recording embeds only meshes inside

* the URDF's own folder (after resolving symbolic links and ``..``), or
* the root of the ``package://NAME/...`` package the URI names, when that root is a ROS package
  (a folder ``NAME`` holding a ``package.xml``, as the built-in robots' packages do);

the visuals of other meshes are dropped with one warning naming the file, unless the caller
allows every mesh (``ocr ... --html FILE --html-any-mesh``). A recording embeds at most
:data:`MAX_MESH_BYTES` per file and :data:`MAX_EMBEDDED_BYTES` in all, counting a mesh once per
visual that draws it (the page holds it once, the browser builds a geometry per visual): past
that it draws a stick figure, with one warning (:func:`mesh_budget`, from file sizes, before any
mesh is read).
"""

from __future__ import annotations

import dataclasses
import stat
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path
from urllib.parse import unquote, urlparse

import defusedxml.ElementTree as SafeET

from ocr.robots.model import RobotModel

__all__ = ["ANY_MESH_OPTION", "MAX_EMBEDDED_BYTES", "MAX_MESH_BYTES", "confine_meshes",
           "mesh_budget", "mesh_is_shareable"]

ANY_MESH_OPTION = "--html-any-mesh"
MAX_MESH_BYTES = 32 << 20
"""Largest mesh file a recording embeds."""
MAX_EMBEDDED_BYTES = 128 << 20
"""Most mesh data a recording embeds, counting a file once per visual that draws it."""


def _inside(path: Path, root: Path) -> bool:
    try:
        path.resolve().relative_to(root.resolve())
    except (ValueError, OSError):
        return False
    return True


def mesh_is_shareable(uri: str, urdf_dir: Path | None, package_dirs: tuple[str, ...]
                      ) -> tuple[Path | None, bool]:
    """The file a mesh URI names (None if none is found) and whether a recording may embed it.

    Args:
        uri: The ``filename`` of a ``<mesh>``.
        urdf_dir: Folder of the URDF file (None for a generated robot).
        package_dirs: Folders in which ``package://`` URIs are looked up.
    """
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        name = rest.split("/", 1)[0]
        for base in package_dirs:
            candidate = Path(base, rest)
            if candidate.is_file():
                root = Path(base, name)
                ok = (root / "package.xml").is_file() and _inside(candidate, root)
                return candidate, ok or (urdf_dir is not None and _inside(candidate, urdf_dir))
        return None, True
    path = Path(unquote(urlparse(uri).path)) if uri.startswith("file://") else Path(uri)
    if not path.is_absolute():
        path = (urdf_dir or Path.cwd()) / path
    if not path.is_file():
        return None, True  # missing: not embedded anyway (the scene draws what loads)
    return path, urdf_dir is not None and _inside(path, urdf_dir)


def confine_meshes(robot: RobotModel, allow_any: bool = False) -> RobotModel:
    """The robot with the visuals whose meshes may not be shared removed (one warning).

    Args:
        robot: A :class:`~ocr.robots.RobotModel`.
        allow_any: Keep every mesh (the explicit ``--html-any-mesh``).

    Returns:
        ``robot`` itself if nothing is dropped, else a copy with edited ``urdf_text``.
    """
    if allow_any:
        return robot
    root = SafeET.fromstring(robot.urdf_text)
    urdf_dir = robot.urdf_path.resolve().parent if robot.urdf_path is not None else None
    skipped: list[Path] = []
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            path, ok = mesh_is_shareable(mesh.get("filename", ""), urdf_dir, robot.package_dirs)
            if not ok and path is not None:  # (a missing file is always ok)
                link.remove(visual)
                skipped.append(path)
    if not skipped:
        return robot
    others = len(set(skipped)) - 1
    warnings.warn(f"{robot.name}: mesh {str(skipped[0])!r}"
                  f"{f' (and {others} other file(s))' if others > 0 else ''} is outside the "
                  "URDF's folder and its packages; not embedded in the recording (pass "
                  f"{ANY_MESH_OPTION} to embed it)", stacklevel=2)
    return dataclasses.replace(robot, urdf_text=ET.tostring(root, encoding="unicode"))


def mesh_budget(robot: RobotModel) -> str | None:
    """Why the meshes of a robot are too large to embed in a recording, or None if they fit.

    Only file sizes are read (``stat``); a FIFO or other non-regular file counts as too large.
    """
    root = SafeET.fromstring(robot.urdf_text)
    urdf_dir = robot.urdf_path.resolve().parent if robot.urdf_path is not None else None
    sizes: dict[Path, int] = {}
    total = 0
    visuals = [v.find("geometry/mesh") for link in root.findall("link")
               for v in link.findall("visual")]
    for mesh in (m for m in visuals if m is not None):
        path, _ = mesh_is_shareable(mesh.get("filename", ""), urdf_dir, robot.package_dirs)
        if path is None:
            continue
        if path not in sizes:
            try:
                info = path.stat()
                sizes[path] = info.st_size if stat.S_ISREG(info.st_mode) else MAX_MESH_BYTES + 1
            except OSError:
                sizes[path] = 0
            if sizes[path] > MAX_MESH_BYTES:
                return (f"{robot.name}: mesh {str(path)!r} is larger than "
                        f"{MAX_MESH_BYTES >> 20} MB (or not a regular file)")
        total += sizes[path]
        if total > MAX_EMBEDDED_BYTES:
            return (f"{robot.name}: its {len(sizes)} mesh file(s), once per visual, would embed "
                    f"more than {MAX_EMBEDDED_BYTES >> 20} MB")
    return None
