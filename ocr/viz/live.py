"""Live meshcat viewer: a local server, the arm's scene, and real-time playback of a run.

The server process itself (bound to 127.0.0.1 only) lives in :mod:`ocr.viz.server`.
"""

from __future__ import annotations

import subprocess
import threading
import time
import weakref

import numpy as np

from ocr.exceptions import VisualizationError
from ocr.robots.model import RobotModel
from ocr.sim.simulate import SimResult
from ocr.viz.recording import check_playback, frame_run
from ocr.viz.scene import ArmScene, require_meshcat, target_poses
from ocr.viz.server import DEFAULT_PORT, HOST, LiveWindow, start_server, stop_process

__all__ = ["DEFAULT_PORT", "HOST", "LiveViewer", "serve"]

_MAX_TRAIL = 600  # trail points sent per frame

class LiveViewer:
    """A running meshcat server showing a run; created by :func:`serve`.

    Attributes:
        url: Page to open in a browser (``http://127.0.0.1:PORT/static/``).
        port: HTTP port the server listens on (127.0.0.1 only).
        process: The server subprocess.
        scene: The arm's scene (pose it yourself with ``scene.set_configuration``).
    """

    def __init__(self, process: subprocess.Popen, window: LiveWindow, scene: ArmScene) -> None:
        self.process, self._window, self.scene = process, window, scene
        self.url = window.web_url
        self.port = int(self.url.rsplit(":", 1)[1].split("/", 1)[0])
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._finalizer = weakref.finalize(self, stop_process, process)

    def _play(self, result: SimResult, speed: float, fps: float, loop: bool,
              wait_for_browser: bool) -> None:
        robot, scene = self.scene.robot, self.scene
        t = np.asarray(result.t, dtype=float)
        targets, rotations = target_poses(robot, result)
        ee = np.array([scene.end_effector(q) for q in result.q])
        try:
            if wait_for_browser:
                self._window.wait_for_browser(self._stop)
            while not self._stop.is_set():
                start = time.monotonic()
                while not self._stop.is_set():
                    now = t[0] + speed * (time.monotonic() - start)
                    k = int(min(np.searchsorted(t, now), len(t) - 1))
                    scene.set_configuration(result.q[k])
                    scene.set_target(targets[k], None if rotations is None else rotations[k])
                    trail = ee[: k + 1: max(1, (k + 1) // _MAX_TRAIL)]
                    scene.set_trail(np.vstack([trail, ee[k]]))
                    if now >= t[-1]:
                        break
                    self._stop.wait(1.0 / fps)
                if not loop:
                    break
                self._stop.wait(1.0)
        except InterruptedError:
            pass
        except BaseException as exc:  # reported through .error; the server may have died
            self.error = exc

    def start(self, result: SimResult, *, speed: float = 1.0, fps: float = 30.0,
              loop: bool = False, wait_for_browser: bool = False) -> None:
        """Play the run in a background thread (real time scaled by speed)."""
        if self._thread is not None and self._thread.is_alive():
            raise VisualizationError("the viewer is already playing; close it first")
        self._thread = threading.Thread(
            target=self._play, args=(result, speed, fps, loop, wait_for_browser),
            name="ocr-meshcat-playback", daemon=True)
        self._thread.start()

    @property
    def playing(self) -> bool:
        """Whether the playback thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the playback to end; True if it has (a looping one never does)."""
        if self._thread is not None:
            self._thread.join(timeout)
        return not self.playing

    def block(self) -> None:
        """Serve until Ctrl-C (or the server process exits), then close."""
        try:
            while self.process.poll() is None:
                time.sleep(0.2)
            if self.error is None:
                self.error = VisualizationError(
                    f"the meshcat server exited with code {self.process.returncode}")
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def close(self) -> None:
        """Stop the playback and the server process (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)
        self._window.close()
        self._finalizer()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def serve(robot: RobotModel, result: SimResult, *, port: int | None = None, speed: float = 1.0,
          open_browser: bool = False, loop: bool = False, wait_for_browser: bool = False,
          fps: float = 30.0, meshes: bool = True) -> LiveViewer:
    """Start a meshcat server on 127.0.0.1, draw the arm and play the run in real time.

    Args:
        robot: The arm the run used.
        result: The run: ``q`` (K, nq), ``x_d`` (K, m), ``t`` (K,) [s].
        port: HTTP port to try first (default 7000); the next free one is taken if it is in use.
        speed: Playback speed relative to real time.
        open_browser: Open the page in the default browser.
        loop: Replay forever (else stay on the last frame).
        wait_for_browser: Start playing when the first browser connects.
        fps: Frames sent per second.
        meshes: Draw the URDF meshes (False: a stick figure).

    Returns:
        The running viewer; call :meth:`LiveViewer.close` (or use it as a context manager).

    Raises:
        VisualizationError: bad port or speed, or the server cannot start.
    """
    mc = require_meshcat()
    first = DEFAULT_PORT if port is None else int(port)
    if not 1 <= first <= 65535:
        raise VisualizationError(f"port {port} is not in 1..65535; give e.g. --port 7000")
    check_playback(robot, result, fps, speed)
    proc, urls = start_server(first)
    window = None
    try:
        window = LiveWindow(urls["zmq_url"], urls["web_url"])
        scene = ArmScene(robot, mc.Visualizer(window=window), meshes=meshes)
        targets = frame_run(scene, result)
        rotations = target_poses(robot, result)[1]
        scene.set_configuration(result.q[0])
        scene.set_target(targets[0], None if rotations is None else rotations[0])
    except BaseException:
        if window is not None:
            window.close()
        stop_process(proc)
        raise
    viewer = LiveViewer(proc, window, scene)
    print(f"meshcat viewer of {robot.name} ({result.controller}): open {viewer.url}", flush=True)
    if open_browser:
        import webbrowser

        webbrowser.open(viewer.url, new=2)
    viewer.start(result, speed=speed, fps=fps, loop=loop, wait_for_browser=wait_for_browser)
    return viewer
