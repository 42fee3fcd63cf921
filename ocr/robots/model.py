"""The robot model: a Pinocchio model plus the Cartesian task it is asked to track.

:func:`load_robot` builds a :class:`RobotModel` from a built-in name or a URDF path. The URDF is
validated by :mod:`ocr.robots.urdf_check` first, because Pinocchio's parser accepts several
physically meaningless files silently (negative masses, zero axes, no joints).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ocr.exceptions import AxesError, FrameError, RobotError, URDFError
from ocr.robots.registry import RobotSpec, get_spec, is_urdf_path, resolve_urdf_path
from ocr.robots.urdf_check import check_urdf_file, check_urdf_text
from ocr.robots.urdf_edit import absolute_mesh_paths, lock_joints, package_dirs_for
from ocr.robots.urdf_limits import decode_urdf, warn_mimic

__all__ = ["AXES", "RobotModel", "load_robot", "parse_axes"]

AXES = "xyz"
_SUPPORTED_JOINTS = ("JointModelR", "JointModelRU", "JointModelP")  # by prefix


@dataclass(frozen=True, eq=False)
class RobotModel:
    """An arm and its Cartesian task.

    Attributes:
        name: Built-in name, or the URDF file's stem.
        model: Pinocchio model, locked joints removed; gravity as requested.
        frame: End-effector frame name.
        frame_id: Its Pinocchio frame index.
        axes: Task axes, a subset of ``"xyz"`` in world coordinates, e.g. ``"xz"``.
        axis_index: Indices of the task axes in (x, y, z), of shape (m,).
        q_home: Home configuration, of shape (nq,).
        effort_limit: Torque bound per joint [N m], of shape (nv,).
        urdf_text: The URDF text the model was built from (joints locked), for visual geometry.
        urdf_path: The source file, or None.
        package_dirs: Folders in which ``package://`` mesh URIs resolve.
        locked: Names of the locked joints.
    """

    name: str
    model: pin.Model
    frame: str
    frame_id: int
    axes: str
    axis_index: np.ndarray
    q_home: np.ndarray
    effort_limit: np.ndarray
    urdf_text: str
    urdf_path: Path | None
    package_dirs: tuple[str, ...]
    locked: tuple[str, ...] = ()

    @property
    def nq(self) -> int:
        """Size of a configuration vector."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of joints (size of a velocity or torque vector), n."""
        return self.model.nv

    @property
    def m(self) -> int:
        """Number of task axes."""
        return len(self.axes)

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints, in velocity order."""
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Configuration ``q ⊕ dq`` (``pinocchio.integrate``)."""
        return pin.integrate(self.model, q, dq)

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Tangent vector ``q1 ⊖ q0`` of shape (nv,) (``pinocchio.difference``)."""
        return pin.difference(self.model, q0, q1)

    def random_configuration(self, rng: np.random.Generator, spread: float = 1.0) -> np.ndarray:
        """A random configuration near home: ``q_home ⊕ u``, ``u`` uniform in ±spread [rad]."""
        return self.integrate(self.q_home, rng.uniform(-spread, spread, self.nv))

    def mass_matrix(self, q: np.ndarray | None = None) -> np.ndarray:
        """Joint-space inertia M(q) [kg m^2 or kg], symmetric, of shape (nv, nv); q defaults
        to home. (``pinocchio.crba`` fills only the upper triangle.)"""
        upper = pin.crba(self.model, self.model.createData(), self.q_home if q is None else q)
        return np.triu(upper) + np.triu(upper, 1).T

    def with_model(self, model: pin.Model) -> RobotModel:
        """The same robot and task with another Pinocchio model (e.g. perturbed inertias)."""
        return dataclasses.replace(self, model=model)

    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry of the arm, from the URDF (meshes resolved through package_dirs).

        Raises:
            RobotError: a mesh file cannot be found or read.
        """
        try:
            return pin.buildGeomFromUrdfString(
                self.model, self.urdf_text, pin.GeometryType.VISUAL,
                package_dirs=list(self.package_dirs),
            )
        except (RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RobotError(
                f"{self.name}: visual geometry could not be loaded ({first}); "
                "check the mesh paths or draw without meshes"
            ) from None


def parse_axes(axes: str, nv: int) -> tuple[str, np.ndarray]:
    """Validate task axes and return them in canonical ``xyz`` order with their indices.

    Raises:
        AxesError: letters outside ``xyz``, repeated, empty, or more axes than joints.
    """
    text = axes.strip().lower()
    if not text or any(c not in AXES for c in text) or len(set(text)) != len(text):
        raise AxesError(
            f"task axes {axes!r} are not a subset of 'xyz'; give e.g. --axes xz or --axes xyz"
        )
    canonical = "".join(c for c in AXES if c in text)
    if len(canonical) > nv:
        raise AxesError(
            f"{len(canonical)} task axes {canonical!r} for a {nv}-joint arm: an arm cannot "
            f"track more axes than it has joints; choose at most {nv} of x, y, z"
        )
    return canonical, np.array([AXES.index(c) for c in canonical], dtype=int)


def _find_frame(model: pin.Model, name: str, source: str) -> int:
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    if not matches:
        names = sorted({f.name for f in model.frames if f.type != pin.FrameType.JOINT})
        raise FrameError(
            f"{source}: no frame named {name!r}; frames are {', '.join(names)}"
        )
    # Names can repeat across kinds (so100 has a link and a joint named "gripper"): prefer the
    # link, then an operational frame, then a fixed joint, then a joint.
    rank = {pin.FrameType.BODY: 0, pin.FrameType.OP_FRAME: 1, pin.FrameType.FIXED_JOINT: 2}
    return min(matches, key=lambda i: rank.get(model.frames[i].type, 3))


def default_frame(model: pin.Model) -> str:
    """The frame at the end of the longest kinematic chain (deepest, last in the tree)."""
    best, best_depth = 0, -1
    for i, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.JOINT:
            continue
        depth = len(model.supports[frame.parentJoint])
        if depth >= best_depth:
            best, best_depth = i, depth
    return model.frames[best].name


def default_axes(model: pin.Model, frame_id: int, q: np.ndarray) -> str:
    """World axes along which the frame moves, at most nv of them, most mobile first kept."""
    data = model.createData()
    rng = np.random.default_rng(0)
    norms = np.zeros(3)
    for _ in range(4):
        qs = pin.integrate(model, q, rng.uniform(-0.5, 0.5, model.nv))
        jac = pin.computeFrameJacobian(model, data, qs, frame_id, pin.LOCAL_WORLD_ALIGNED)
        jac = np.reshape(jac, (6, model.nv))[:3]  # a 1-joint model comes back as a vector
        norms += np.linalg.norm(jac, axis=1)
    moving = [i for i in np.argsort(-norms) if norms[i] > 1e-9 * max(norms.max(), 1.0)]
    keep = sorted(moving[: model.nv]) or [0]
    return "".join(AXES[i] for i in keep)


def _check_joint_types(model: pin.Model, source: str) -> None:
    for i in range(1, model.njoints):
        kind = model.joints[i].shortname()
        if model.joints[i].nv != 1 or not kind.startswith(_SUPPORTED_JOINTS):
            raise URDFError(
                f"{source}: joint {model.names[i]!r} is a {kind}; ocr controls arms of "
                "revolute, continuous and prismatic joints: lock it with --lock"
            )


def load_robot(
    robot: str | Path,
    *,
    frame: str | None = None,
    axes: str | None = None,
    lock: dict[str, float] | list[str] | tuple[str, ...] | None = None,
    gravity: np.ndarray | tuple[float, float, float] | None = None,
    q_home: np.ndarray | None = None,
) -> RobotModel:
    """Load an arm from a built-in name or a URDF path.

    Args:
        robot: Built-in name (see ``ocr robots``) or path to a URDF file.
        frame: End-effector frame; default: the built-in's, or the frame at the end of the
            longest chain.
        axes: Task axes, a subset of ``"xyz"`` with at most nv letters; default: the built-in's,
            or the world axes along which the frame moves.
        lock: Joints to lock, as names (locked at 0) or a name-to-value mapping [rad or m];
            default: the built-in's (e.g. Panda's fingers). Pass ``{}`` to lock nothing.
        gravity: Gravity vector in the world frame [m/s^2]; default (0, 0, -9.81).
        q_home: Home configuration of shape (nq,); default: the built-in's, or neutral.

    Raises:
        UnknownRobotError, URDFError, FrameError, AxesError: with a one-line message.
    """
    spec: RobotSpec | None = None
    text = str(robot)
    is_path = is_urdf_path(robot)
    path: Path | None
    if is_path:
        path = Path(text).expanduser()
        package_dirs = package_dirs_for(path) if path.exists() else ()
        name = path.stem
    else:
        spec = get_spec(text)
        name = spec.name
        path, package_dirs = (None, ()) if spec.source in ("generated", "random") else \
            resolve_urdf_path(spec)
    if path is not None:
        check_urdf_file(path)
        urdf_text = decode_urdf(path.read_bytes(), str(path))  # per BOM / XML declaration
    elif spec is not None and spec.source == "random":
        from ocr.robots.random_arm import random_arm_urdf

        urdf_text = random_arm_urdf(int(spec.urdf))
        check_urdf_text(urdf_text, name)
    elif spec is not None:  # a generated planar arm (a registry name without a file)
        from ocr.robots.planar import planar_arm_urdf, uniform_planar_links

        urdf_text = planar_arm_urdf(uniform_planar_links(int(spec.urdf)), name=name)
        check_urdf_text(urdf_text, name)
    source = spec.name if spec is not None else path.name if path is not None else name

    if lock is None:
        locks = dict(spec.lock) if spec else {}
    elif isinstance(lock, dict):
        locks = {str(k): float(v) for k, v in lock.items()}
    else:
        locks = {str(k): 0.0 for k in lock}
    urdf_text = lock_joints(urdf_text, locks, source)
    warn_mimic(urdf_text, source)  # a coupling Pinocchio would silently drop
    if path is not None:
        urdf_text = absolute_mesh_paths(urdf_text, path.resolve().parent)
    try:
        model = pin.buildModelFromXML(urdf_text)
    except (RuntimeError, ValueError) as exc:
        raise URDFError(f"{source}: Pinocchio could not build the model ({exc}); "
                        "check the file with `ocr verify`") from None
    if model.nv == 0:
        raise URDFError(f"{source}: no movable joint left after locking; lock fewer joints")
    _check_joint_types(model, source)
    if spec and spec.tip:
        tip_name, parent, offset = spec.tip
        parent_frame = model.frames[_find_frame(model, parent, source)]
        model.addFrame(pin.Frame(tip_name, parent_frame.parentJoint, model.getFrameId(parent),
                                 parent_frame.placement * pin.SE3(np.eye(3), np.array(offset)),
                                 pin.FrameType.OP_FRAME))
    if spec and spec.limits:
        model.lowerPositionLimit = np.full(model.nq, spec.limits[0])
        model.upperPositionLimit = np.full(model.nq, spec.limits[1])
    if gravity is not None:
        g = np.asarray(gravity, dtype=float).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise RobotError(f"gravity {gravity!r} is not a finite 3-vector; give e.g. 0 0 -9.81")
        model.gravity = pin.Motion(g, np.zeros(3))

    frame_name = frame or (spec.frame if spec else default_frame(model))
    frame_id = _find_frame(model, frame_name, source)

    if q_home is not None:
        home = np.asarray(q_home, dtype=float).reshape(-1)
        if home.shape != (model.nq,) or not np.all(np.isfinite(home)):
            raise RobotError(f"{source}: home configuration needs {model.nq} finite numbers")
    elif spec and len(spec.home) == model.nv:
        home = pin.integrate(model, pin.neutral(model), np.array(spec.home))
    else:
        home = pin.neutral(model)

    axes_text = axes or (spec.axes if spec else default_axes(model, frame_id, home))
    axes_text, axis_index = parse_axes(axes_text, model.nv)

    effort = np.array(model.effortLimit, dtype=float)
    if spec and spec.effort is not None:
        effort = np.where(effort > 0, effort, spec.effort)
    effort = np.where((effort > 0) & np.isfinite(effort), effort, np.inf)
    return RobotModel(
        name=name, model=model, frame=model.frames[frame_id].name, frame_id=frame_id,
        axes=axes_text, axis_index=axis_index, q_home=home, effort_limit=effort,
        urdf_text=urdf_text, urdf_path=path, package_dirs=tuple(package_dirs),
        locked=tuple(locks),
    )
