"""An arm in a meshcat scene: its visual geometry, the desired path, the target and a trail.

Geometry comes from the URDF through :meth:`ocr.robots.RobotModel.visual_model`: meshes (STL,
OBJ, DAE) are sent as files, boxes, cylinders and spheres as meshcat primitives, coloured by
``meshColor``. When meshes are missing the arm is still drawn: the visuals that load plus a stick
figure (cylinders between joint origins), with one warning. Per-frame poses come from
``pinocchio.updateGeometryPlacements``.

meshcat 0.3.2's orbit controls always look at the viewer's world origin, so :meth:`ArmScene.frame`
translates the scene (and the grid) to put the centre of what must be seen there.
"""

from __future__ import annotations

import warnings
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ocr.exceptions import RobotError, VisualizationError
from ocr.robots.model import RobotModel
from ocr.viz.geometry import geometry_without_missing_meshes, material, meshcat_shape

if TYPE_CHECKING:
    from ocr.sim import SimResult

__all__ = ["ArmScene", "home_position", "require_meshcat", "target_poses", "task_to_world"]

_PATH_COLOUR, _TRAIL_COLOUR, _TARGET_COLOUR, _STICK_COLOUR = 0xFF8C00, 0x00C853, 0xE53935, 0xFFB300
_FOV = 45.0  # vertical field of view of the camera [deg] (meshcat's default, 75, distorts more)
_MIN_ASPECT = 1.2  # framing holds for windows at least this wide (width / height)


def require_meshcat() -> ModuleType:
    """Import meshcat (lazily), or raise an error that says how to install it.

    Raises:
        VisualizationError: meshcat is not installed.
    """
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
            import meshcat.transformations  # noqa: F401
    except ImportError as exc:
        raise VisualizationError(
            f"meshcat cannot be imported ({exc}); install it with `pip install meshcat>=0.3.2`"
        ) from None
    return meshcat


def home_position(robot: RobotModel) -> np.ndarray:
    """World position of the end-effector frame at the home configuration [m], shape (3,)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_home)
    return data.oMf[robot.frame_id].translation.copy()


def task_to_world(robot: RobotModel, x_task: np.ndarray, x_home_world: np.ndarray) -> np.ndarray:
    """Lift task positions to world points: the axes not in the task keep their home value.

    Args:
        robot: The arm (its ``axis_index`` says where the task coordinates go).
        x_task: Task positions [m], of shape (m,) or (K, m).
        x_home_world: World end-effector position at home [m], of shape (3,).

    Returns:
        World points [m], of shape (3,) or (K, 3).
    """
    x = np.asarray(x_task, dtype=float)
    if x.shape[-1:] != (robot.m,):
        raise VisualizationError(f"task positions have {x.shape[-1:]} coordinates but the task "
                                 f"{robot.axes!r} has {robot.m}; pass the robot the run used")
    world = np.broadcast_to(np.asarray(x_home_world, dtype=float), x.shape[:-1] + (3,)).copy()
    world[..., robot.axis_index] = x
    return world


def target_poses(robot: RobotModel, result: SimResult) -> tuple[np.ndarray, np.ndarray | None]:
    """A run's targets as world points (K, 3) [m] and, for an orientation or pose task, their
    rotations (K, 3, 3) (from ``pose_d``; None for a position task). An orientation task has
    no position target: its target frame is drawn at the tool."""
    pose_d = getattr(result, "pose_d", None)
    if pose_d is None:
        return task_to_world(robot, result.x_d, home_position(robot)), None
    pose_d = np.asarray(pose_d, dtype=float)
    points = pose_d[:, :3].copy()
    meta = result.meta if isinstance(result.meta, dict) else {}
    if (meta.get("task") or {}).get("kind") == "orientation":
        data = robot.model.createData()
        for k, q in enumerate(np.asarray(result.q, dtype=float)):
            pin.framesForwardKinematics(robot.model, data, q)
            points[k] = data.oMf[robot.frame_id].translation
    return points, pose_d[:, 3:].reshape(-1, 3, 3).copy()


class ArmScene:
    """The arm and its task drawn under ``viewer[prefix]``.

    Nodes (relative to the prefix): ``arm/<geometry>`` (posed by :meth:`set_configuration`),
    ``path`` (desired path), ``trail`` (end-effector trail), ``target`` (marker sphere); for an
    orientation or pose task (:meth:`show_frames`) ``target_frame`` and ``tool_frame``, small
    axis triads (x red, y green, z blue) of the target's and the tool's orientation.

    Args:
        robot: The arm.
        viewer: A ``meshcat.Visualizer`` (or anything with its ``__getitem__``/``set_object``/
            ``set_transform``/``set_property``/``delete`` interface).
        meshes: Draw the URDF's visual geometry; False draws a stick figure only.
        prefix: Node under which everything is drawn.

    Attributes:
        nodes: Arm node names (relative to the prefix) in :meth:`transforms` order.
        size: Characteristic length of the arm [m] (sum of joint offsets).
        fallback: Why the stick figure is drawn (missing meshes, ``meshes=False``), or "".
    """

    def __init__(self, robot: RobotModel, viewer: Any, meshes: bool = True, prefix: str = "ocr"
                 ) -> None:
        self._mc = require_meshcat()
        self.robot = robot
        self.viewer = viewer
        self.prefix = prefix.strip("/") or "ocr"
        self.root = viewer[self.prefix]
        model = robot.model
        self._data = model.createData()
        lengths = [np.linalg.norm(model.jointPlacements[j].translation)
                   for j in range(1, model.njoints)]
        tip = model.frames[robot.frame_id].placement.translation
        self.size = max(float(sum(lengths) + np.linalg.norm(tip)), 0.1)
        self.fallback = ""
        self._geom, self._geom_data = None, None
        self._geom_nodes: list[tuple[int, str]] = []  # (geometry index, node)
        self._stick_nodes: list[tuple[int, str]] = []  # (joint index, node)
        self._has_target = False
        self.frames = False
        geom = None
        if meshes:
            try:
                geom = robot.visual_model()
            except RobotError as exc:
                self.fallback = str(exc)
                geom = geometry_without_missing_meshes(robot)
                warnings.warn(f"{exc}; drawing the geometry that loads and a stick figure",
                              stacklevel=2)
        else:
            self.fallback = "meshes=False"
        self.nodes: list[str] = []
        if geom is not None:
            self._add_geometry(geom)
        if self.fallback or not self.nodes:
            self._add_stick_figure()
        self.set_configuration(robot.q_home)

    # -- building ---------------------------------------------------------------------------

    def _add_geometry(self, geom: pin.GeometryModel) -> None:
        mg = self._mc.geometry
        skipped = []
        cache: dict = {}  # a mesh file shared by many visuals is read once
        for i, obj in enumerate(geom.geometryObjects):
            converted = meshcat_shape(mg, obj, cache)
            if converted is None:
                skipped.append(obj.name)
                continue
            shape, intrinsic = converted
            node = "arm/" + obj.name.replace("/", "_")
            self.root[node]["shape"].set_object(shape, material(mg, obj.meshColor))
            self.root[node]["shape"].set_transform(intrinsic)
            self.nodes.append(node)
            self._geom_nodes.append((i, node))
        if skipped:
            warnings.warn(f"{self.robot.name}: {len(skipped)} visual geometries of unsupported "
                          f"type not drawn ({', '.join(skipped[:3])}...)", stacklevel=3)
        self._geom, self._geom_data = geom, geom.createData()

    def _add_stick_figure(self) -> None:
        """Cylinders between consecutive joint origins (and to the end-effector), joint balls."""
        mg = self._mc.geometry
        model = self.robot.model
        radius = float(np.clip(0.03 * self.size, 0.004, 0.04))
        material = mg.MeshPhongMaterial(color=_STICK_COLOUR)
        segments = [(model.parents[j], model.jointPlacements[j].translation, f"link{j}")
                    for j in range(1, model.njoints)]
        frame = model.frames[self.robot.frame_id]
        segments.append((frame.parentJoint, frame.placement.translation, "tip"))
        for joint, offset, name in segments:
            length = float(np.linalg.norm(offset))
            if length > 1e-6:
                axis = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), offset / length)
                local = np.eye(4)
                local[:3, :3], local[:3, 3] = axis.matrix(), 0.5 * np.asarray(offset)
                node = f"arm/stick_{name}"
                self.root[node]["shape"].set_object(mg.Cylinder(length, radius), material)
                self.root[node]["shape"].set_transform(local)
                self.nodes.append(node)
                self._stick_nodes.append((joint, node))
        for j in range(1, model.njoints):
            node = f"arm/stick_joint{j}"
            self.root[node]["shape"].set_object(mg.Sphere(1.4 * radius), material)
            self.nodes.append(node)
            self._stick_nodes.append((j, node))

    # -- per-frame state --------------------------------------------------------------------

    def transforms(self, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """World poses of the arm nodes at configuration q (nq,): ``(node, (4, 4) matrix)``."""
        model, data = self.robot.model, self._data
        q = np.asarray(q, dtype=float)
        if q.shape != (model.nq,):
            raise VisualizationError(f"configuration of shape {q.shape} for {self.robot.name}, "
                                     f"which has nq = {model.nq}; pass the robot the run used")
        out = []
        if self._geom is not None:
            pin.updateGeometryPlacements(model, data, self._geom, self._geom_data, q)
            out += [(node, self._geom_data.oMg[i].homogeneous) for i, node in self._geom_nodes]
        else:
            pin.forwardKinematics(model, data, q)
        for joint, node in self._stick_nodes:
            out.append((node, data.oMi[joint].homogeneous))
        return out

    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """World position of the end-effector frame at q [m], shape (3,)."""
        pin.framesForwardKinematics(self.robot.model, self._data, np.asarray(q, dtype=float))
        return self._data.oMf[self.robot.frame_id].translation.copy()

    def key_points(self, q: np.ndarray) -> np.ndarray:
        """Points the camera must see at q: joint and geometry origins, end-effector (P, 3)."""
        points = [m[:3, 3] for _, m in self.transforms(q)]
        points += [self._data.oMi[j].translation for j in range(self.robot.model.njoints)]
        points.append(self.end_effector(q))
        return np.array(points)

    def set_configuration(self, q: np.ndarray) -> None:
        """Pose the arm at configuration q, of shape (nq,) (and the tool triad, if shown)."""
        for node, matrix in self.transforms(q):
            self.root[node].set_transform(matrix)
        if self.frames:
            self.root["tool_frame"].set_transform(self.tool_pose(q))

    def tool_pose(self, q: np.ndarray) -> np.ndarray:
        """World pose (4, 4) of the end-effector frame at q."""
        pin.framesForwardKinematics(self.robot.model, self._data, np.asarray(q, dtype=float))
        return self._data.oMf[self.robot.frame_id].homogeneous.copy()

    def show_frames(self) -> None:
        """Draw the target's and the tool's frames as axis triads (orientation and pose
        tasks), sized to the arm."""
        if self.frames:
            return
        self.frames = True
        scale = float(np.clip(0.12 * self.size, 0.03, 0.15))
        for node in ("target_frame", "tool_frame"):
            self.root[node].set_object(self._mc.geometry.triad(scale))

    def set_target(self, x3: np.ndarray, rotation: np.ndarray | None = None) -> None:
        """Put the target marker at world point x3 [m], shape (3,), and, with a rotation (3, 3),
        the target triad (:meth:`show_frames`)."""
        if not self._has_target:
            self._has_target = True
            radius = float(np.clip(0.04 * self.size, 0.004, 0.03))
            self.root["target"].set_object(
                self._mc.geometry.Sphere(radius),
                self._mc.geometry.MeshPhongMaterial(color=_TARGET_COLOUR))
        matrix = np.eye(4)
        matrix[:3, 3] = np.asarray(x3, dtype=float).reshape(3)
        self.root["target"].set_transform(matrix)
        if rotation is not None:
            self.show_frames()
            matrix[:3, :3] = np.asarray(rotation, dtype=float).reshape(3, 3)
            self.root["target_frame"].set_transform(matrix)

    def set_line(self, node: str, points: np.ndarray, colour: int) -> None:
        """Draw a polyline through world points (K, 3) [m] at ``node``; fewer than 2: delete."""
        pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) < 2:
            self.root[node].delete()
            return
        mg = self._mc.geometry
        self.root[node].set_object(mg.Line(mg.PointsGeometry(np.ascontiguousarray(pts.T)),
                                           mg.LineBasicMaterial(color=colour)))

    def set_path(self, points: np.ndarray) -> None:
        """Draw the desired path through world points (K, 3) [m]."""
        self.set_line("path", points, _PATH_COLOUR)

    def set_trail(self, points: np.ndarray) -> None:
        """Draw the end-effector trail through world points (K, 3) [m]."""
        self.set_line("trail", points, _TRAIL_COLOUR)

    def set_background(self, top: tuple[float, float, float] = (1.0, 1.0, 1.0),
                       bottom: tuple[float, float, float] = (0.86, 0.88, 0.92)) -> None:
        """Background gradient colours, RGB in [0, 1] (default light, for contrast)."""
        background = self.viewer["/Background"]
        background.set_property("top_color", [float(c) for c in top])
        background.set_property("bottom_color", [float(c) for c in bottom])

    # -- camera -----------------------------------------------------------------------------

    def view_direction(self) -> np.ndarray:
        """Unit vector from the scene centre toward the camera, shape (3,).

        Two task axes are seen face-on (first axis to the right, second up, slight elevation);
        otherwise an oblique view from the front right.
        """
        if self.robot.m == 2:
            a, b = np.eye(3)[self.robot.axis_index]
            d = np.cross(a, b)
            d = d + (np.array([0.0, -0.8, 0.0]) if abs(d[2]) > 0.9 else np.array([0, 0, 0.3]))
        else:
            d = np.array([1.4, -1.0, 0.8])
        return d / np.linalg.norm(d)

    def frame(self, points: np.ndarray, direction: np.ndarray | None = None) -> np.ndarray:
        """Point the default camera so that every world point (P, 3) [m] is in view.

        Translates the scene root and ``/Axes`` so that the centre of the points is at the orbit
        target (the viewer's origin), puts ``/Grid`` under the lowest point (a floor), and places
        ``/Cameras/default``'s camera.

        Returns:
            The world point at the centre of the view [m], shape (3,).
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        pad = 0.06 * self.size + 0.02
        lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
        centre = 0.5 * (lo + hi)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])]) - centre
        d = self.view_direction() if direction is None else np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        right = np.cross(-d, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, -d)
        tan_v = np.tan(0.5 * np.deg2rad(_FOV))
        need = corners @ d + np.maximum(np.abs(corners @ right) / (_MIN_ASPECT * tan_v),
                                        np.abs(corners @ up) / tan_v)
        distance = float(max(need.max() * 1.05, 0.2))
        shift = np.eye(4)
        shift[:3, 3] = -centre
        self.root.set_transform(shift)
        self.viewer["/Axes"].set_transform(shift)
        shift[2, 3] = min(lo[2], 0.0) - centre[2]  # the grid is a floor under everything
        self.viewer["/Grid"].set_transform(shift)
        eye = distance * d  # world offset from the centre; the camera node is rotated by Rx(pi/2)
        camera = self.viewer["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])
        camera.set_property("fov", _FOV)
        return centre
