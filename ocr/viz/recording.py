"""A standalone HTML recording of a run: meshcat's viewer, the scene and an animation, no server.

meshcat 0.3.2 makes static HTML by asking its server for the scene (``Visualizer.static_html``),
so it needs a running server, and its HTML replays commands through ``fetch`` promises whose
order is not guaranteed (the animation may be loaded before the objects it moves). Here the
commands go to a recording "window" instead of a server, and the page decodes and runs them in
order with meshcat's own viewer bundle (``meshcat/viewer/dist/main.min.js``) inlined.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ocr.exceptions import ResultsError, VisualizationError
from ocr.robots.model import RobotModel
from ocr.sim.simulate import SimResult
from ocr.viz.html_page import build_html
from ocr.viz.mesh_policy import confine_meshes, mesh_budget
from ocr.viz.playback import MAX_FRAMES, check_frames, check_playback
from ocr.viz.scene import ArmScene, require_meshcat, target_poses

__all__ = ["MAX_FRAMES", "RecordingWindow", "build_html", "check_frames", "check_playback",
           "frame_run", "record_animation", "write_html"]

_MAX_TRAIL_CHUNKS = 120
class _Node:
    __slots__ = ("children", "object", "properties", "transform")

    def __init__(self) -> None:
        self.children: dict[str, _Node] = {}
        self.object: bytes | None = None
        self.properties: list[bytes] = []
        self.transform: bytes | None = None


class RecordingWindow:
    """A meshcat window that keeps the scene (as the server would) instead of sending it.

    Use as ``meshcat.Visualizer(window=RecordingWindow())``. Later commands replace earlier ones
    on the same node, like the meshcat server's scene tree.
    """

    web_url = None

    def __init__(self) -> None:
        import umsgpack

        self._pack = umsgpack.packb
        self.root = _Node()
        self.animation: bytes | None = None

    def _node(self, path: str, create: bool = True) -> _Node | None:
        node = self.root
        for name in filter(None, path.split("/")):
            if name not in node.children:
                if not create:
                    return None
                node.children[name] = _Node()
            node = node.children[name]
        return node

    def send(self, command: Any) -> None:
        """Record one meshcat command (SetObject, SetTransform, SetProperty, ...)."""
        data = command.lower()
        packed = self._pack(data)
        kind, path = data["type"], data["path"]
        if kind == "set_animation":
            self.animation = packed
        elif kind == "delete":
            names = [n for n in path.split("/") if n]
            if not names:
                self.root = _Node()
            elif (parent := self._node("/".join(names[:-1]), create=False)) is not None:
                parent.children.pop(names[-1], None)
        else:
            node = self._node(path)
            assert node is not None  # (created on the way)
            if kind == "set_object":
                node.object, node.properties = packed, []
            elif kind == "set_transform":
                node.transform = packed
            elif kind == "set_property":
                node.properties.append(packed)
            else:
                raise VisualizationError(f"meshcat command {kind!r} cannot be recorded")

    def commands(self) -> list[bytes]:
        """The scene as msgpack commands: objects, properties, transforms, then the animation."""
        out: list[bytes] = []
        stack = [self.root]
        while stack:
            node = stack.pop()
            if node.object is not None:
                out.append(node.object)
            out += node.properties
            if node.transform is not None:
                out.append(node.transform)
            stack.extend(reversed(list(node.children.values())))
        if self.animation is not None:
            out.append(self.animation)
        return out


def frame_run(scene: ArmScene, result: SimResult) -> np.ndarray:
    """Draw a run's desired path and frame the camera on it and on the arm along the run.

    Args:
        scene: The arm's scene.
        result: A :class:`~ocr.sim.SimResult` with ``q`` (K, nq) and ``x_d`` (K, m).

    Returns:
        The desired positions lifted to world points [m], of shape (K, 3) (an orientation or
        pose task's target rotations: :func:`~ocr.viz.scene.target_poses`).
    """
    targets, rotations = target_poses(scene.robot, result)
    if rotations is not None:
        scene.show_frames()
    scene.set_path(targets[:: max(1, len(targets) // 2000)])
    stride = max(1, len(result.q) // 40)
    samples = list(result.q[::stride]) + [result.q[-1]]
    trail = np.array([scene.end_effector(q) for q in samples])
    scene.frame(np.vstack([targets, trail] + [scene.key_points(q) for q in samples]))
    scene.set_background()
    return targets


def _frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Sample index shown at each animation frame (real time scaled by speed)."""
    duration = (t[-1] - t[0]) / speed
    frames = int(np.floor(duration * fps + 1e-9)) + 1
    times = t[0] + np.arange(frames) * speed / fps
    return np.clip(np.searchsorted(t, times - 1e-12), 0, len(t) - 1)


def record_animation(scene: ArmScene, result: SimResult, fps: float = 30.0, speed: float = 1.0
                     ) -> None:
    """Draw the path and send a meshcat Animation of the run (arm, target, growing trail).

    Args:
        scene: The arm's scene, built on the visualizer that receives the animation.
        result: The run; ``q`` (K, nq), ``x_d`` (K, m), ``t`` (K,).
        fps: Animation frames per second of wall time.
        speed: Playback speed (2 plays twice as fast as real time).
    """
    mc = require_meshcat()
    robot = scene.robot
    check_playback(robot, result, fps, speed)
    check_frames(np.asarray(result.t, dtype=float), fps, speed)
    index = _frame_indices(np.asarray(result.t, dtype=float), fps, speed)
    targets = frame_run(scene, result)[index]
    rotations = target_poses(robot, result)[1]
    rotations = None if rotations is None else rotations[index]
    trail = np.array([scene.end_effector(result.q[k]) for k in index])
    scene.set_target(targets[0], None if rotations is None else rotations[0])

    anim = mc.animation.Animation(default_framerate=fps)
    for i, k in enumerate(index):
        with anim.at_frame(scene.viewer, i) as frame:
            base = frame[scene.prefix]
            for node, matrix in scene.transforms(result.q[k]):
                base[node].set_transform(matrix)
            target = np.eye(4)
            target[:3, 3] = targets[i]
            base["target"].set_transform(target)
            if rotations is not None:  # the target's and the tool's frames
                target[:3, :3] = rotations[i]
                base["target_frame"].set_transform(target)
                base["tool_frame"].set_transform(scene.tool_pose(result.q[k]))
    # The trail grows in chunks, each revealed when the end-effector has drawn it.
    chunks = min(_MAX_TRAIL_CHUNKS, len(index) - 1)
    bounds: np.ndarray | list[int] = (np.linspace(0, len(index) - 1, chunks + 1).round()
                                      .astype(int) if chunks else [])
    for c in range(chunks):
        a, b = bounds[c], bounds[c + 1]
        node = f"trail_rec/{c:03d}"
        scene.set_line(node, trail[a:b + 1], 0x00C853)
        with anim.at_frame(scene.viewer, 0) as frame:
            frame[scene.prefix][node].set_property("visible", "boolean", False)
        with anim.at_frame(scene.viewer, int(b)) as frame:
            frame[scene.prefix][node].set_property("visible", "boolean", True)
    scene.set_configuration(result.q[index[0]])
    scene.viewer.set_animation(anim, play=True, repetitions=1)


def write_html(robot: RobotModel, result: SimResult, path: str | os.PathLike[str], *,
               fps: float = 30.0, speed: float = 1.0, overwrite: bool = False,
               meshes: bool = True, any_mesh: bool = False) -> Path:
    """Write a standalone HTML recording of a run, playable in a browser with no server.

    Args:
        robot: The arm the run used.
        result: The run.
        path: Output file (``.html``).
        fps: Animation frames per second.
        speed: Playback speed relative to real time.
        overwrite: Replace an existing file.
        meshes: Draw the URDF meshes (False: a stick figure).
        any_mesh: Embed every mesh the URDF names; by default only those inside the URDF's
            folder or its ROS packages (:mod:`ocr.viz.mesh_policy`; others: one warning).

    Returns:
        The path written.

    Raises:
        ResultsError: the file exists and overwrite is False, or it cannot be written.
        VisualizationError: bad speed or fps, or a result that does not fit the robot.
    """
    mc = require_meshcat()
    out = Path(path).expanduser()
    if out.exists() and not overwrite:
        raise ResultsError(f"{out} already exists; pass --overwrite (overwrite=True) to replace "
                           "it or choose another file")
    if out.exists() and out.is_dir():
        raise ResultsError(f"{out} is a folder; give a file name such as {out / 'run.html'}")
    check_playback(robot, result, fps, speed)
    check_frames(np.asarray(result.t, dtype=float), fps, speed)
    shown = confine_meshes(robot, any_mesh) if meshes else robot
    too_large = mesh_budget(shown) if meshes else None
    if too_large:  # checked from the file sizes, before any mesh is read
        warnings.warn(f"{too_large}; the recording draws a stick figure instead", stacklevel=2)
        meshes = False
    window = RecordingWindow()
    viewer = mc.Visualizer(window=window)
    scene = ArmScene(shown, viewer, meshes=meshes)
    record_animation(scene, result, fps=fps, speed=speed)
    html = build_html(window, title=f"ocr: {robot.name}, {result.controller}")
    if not out.parent.is_dir():
        raise ResultsError(f"folder {out.parent} does not exist; create it or write elsewhere")
    tmp = None
    try:  # the temporary file too: a read-only folder is one line
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(html)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a recording is meant to be shared
        os.replace(tmp, out)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise ResultsError(f"cannot write {out} ({exc.strerror}); check the folder's "
                           "permissions and free space") from None
    return out
