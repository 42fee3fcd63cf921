"""Live meshcat viewer: a local server, the arm's scene, and real-time playback of a run.

meshcat 0.3.2's ``meshcat-server`` serves its web page with tornado's ``app.listen(port)``, which
binds every interface, and takes no host option. ocr starts its own small server process instead,
built on meshcat's ``ZMQWebSocketBridge`` but listening on 127.0.0.1 only (the HTTP/WebSocket
port, next free one from the one asked for, and the ZeroMQ port, chosen by the system).
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from pathlib import Path

import numpy as np

from ocr.exceptions import VisualizationError
from ocr.robots.model import RobotModel
from ocr.sim.simulate import SimResult
from ocr.viz.recording import check_playback, frame_run
from ocr.viz.scene import ArmScene, home_position, require_meshcat, task_to_world

__all__ = ["DEFAULT_PORT", "HOST", "LiveViewer", "serve"]

HOST = "127.0.0.1"
DEFAULT_PORT = 7000
_PORT_ATTEMPTS = 100
_STARTUP_TIMEOUT = 30.0  # [s]
_REPLY_TIMEOUT = 10.0  # [s]
_MAX_TRAIL = 600  # points sent per frame


def _server_main(argv: list[str] | None = None) -> None:
    """Entry point of the server process: meshcat's bridge bound to the loopback interface."""
    import argparse

    import tornado.ioloop
    import zmq
    from meshcat.servers import zmqserver

    parser = argparse.ArgumentParser(prog="ocr-meshcat-server")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    args = parser.parse_args(argv)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def __init__(self, port: int) -> None:  # replaces the base one, which binds 0.0.0.0
            self.host = HOST
            self.websocket_pool = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.zmq_socket, self.zmq_stream, _ = self.setup_zmq(f"tcp://{HOST}:*")
            self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
            for candidate in range(port, min(port + _PORT_ATTEMPTS, 65536)):
                try:
                    self.app.listen(candidate, address=HOST)
                except OSError:
                    continue
                break
            else:
                raise SystemExit(f"no free port in {port}..{port + _PORT_ATTEMPTS - 1}")
            self.fileserver_port = candidate
            self.web_url = f"http://{HOST}:{candidate}/static/"
            self.tree = zmqserver.SceneTree()

        def wait_for_websockets(self) -> None:
            # The base class replies on the raw socket from a timer, outside the stream's
            # handler; with pyzmq's edge-triggered events the stream then misses every later
            # request. Replying through the stream keeps it consistent.
            if self.websocket_pool:
                self.zmq_stream.send(b"ok")
            else:
                self.ioloop.call_later(0.1, self.wait_for_websockets)

    bridge = LoopbackBridge(args.port)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}", flush=True)
    sys.stdout = sys.stderr  # nobody reads the pipe any more
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def _read_urls(proc: subprocess.Popen, timeout: float) -> dict[str, str]:
    """The ``zmq_url=`` and ``web_url=`` lines the server prints when it is ready."""
    urls: dict[str, str] = {}
    buffer = b""
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while len(urls) < 2 and time.monotonic() < deadline:
            if not sel.select(timeout=0.1):
                if proc.poll() is not None:
                    break
                continue
            chunk = os.read(proc.stdout.fileno(), 4096)
            if not chunk:
                break
            buffer += chunk
            *lines, buffer = buffer.split(b"\n")
            for line in lines:
                key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    urls[key] = value
    return urls


def _stop_process(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


class _LiveWindow:
    """A meshcat window speaking ZeroMQ to the server, with timeouts and a lock."""

    web_url: str

    def __init__(self, zmq_url: str, web_url: str) -> None:
        import umsgpack
        import zmq

        self._zmq, self._pack = zmq, umsgpack.packb
        self.web_url, self.zmq_url = web_url, zmq_url
        self._context = zmq.Context.instance()
        self._socket = self._context.socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(zmq_url)
        self._lock = threading.Lock()
        self.broken = False

    def request(self, frames: list[bytes], timeout: float | None = _REPLY_TIMEOUT,
                stop: threading.Event | None = None) -> bytes:
        """Send frames and wait for the reply (forever if timeout is None, unless stopped)."""
        with self._lock:
            if self.broken:
                raise VisualizationError("the meshcat server stopped answering; restart the "
                                         "viewer")
            self._socket.send_multipart(frames)
            deadline = None if timeout is None else time.monotonic() + timeout
            while not self._socket.poll(100, self._zmq.POLLIN):
                if (stop is not None and stop.is_set()) or (
                        deadline is not None and time.monotonic() > deadline):
                    self.broken = True  # a REQ socket cannot send before it has a reply
                    if stop is not None and stop.is_set():
                        raise InterruptedError("viewer closed")
                    raise VisualizationError(
                        f"the meshcat server did not answer within {timeout:g} s; "
                        "check that its process is running, or restart the viewer")
            return self._socket.recv()

    def send(self, command) -> None:
        """Send one meshcat command (the interface ``meshcat.Visualizer`` uses)."""
        data = command.lower()
        self.request([data["type"].encode(), data["path"].encode(), self._pack(data)])

    def wait_for_browser(self, stop: threading.Event) -> None:
        """Block until a browser has connected (or stop is set: InterruptedError)."""
        self.request([b"wait"], timeout=None, stop=stop)

    def close(self) -> None:
        with self._lock:
            self._socket.close(linger=0)
            self.broken = True


class LiveViewer:
    """A running meshcat server showing a run; created by :func:`serve`.

    Attributes:
        url: Page to open in a browser (``http://127.0.0.1:PORT/static/``).
        port: HTTP port the server listens on (127.0.0.1 only).
        process: The server subprocess.
        scene: The arm's scene (pose it yourself with ``scene.set_configuration``).
    """

    def __init__(self, process: subprocess.Popen, window: _LiveWindow, scene: ArmScene) -> None:
        self.process, self._window, self.scene = process, window, scene
        self.url = window.web_url
        self.port = int(self.url.rsplit(":", 1)[1].split("/", 1)[0])
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._finalizer = weakref.finalize(self, _stop_process, process)

    def _play(self, result: SimResult, speed: float, fps: float, loop: bool,
              wait_for_browser: bool) -> None:
        robot, scene = self.scene.robot, self.scene
        t = np.asarray(result.t, dtype=float)
        targets = task_to_world(robot, result.x_d, home_position(robot))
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
                    scene.set_target(targets[k])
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


def _start_server(port: int) -> tuple[subprocess.Popen, dict[str, str]]:
    package_root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    errors = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", "from ocr.viz.live import _server_main; _server_main()",
         "--port", str(port)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=errors, env=env,
        start_new_session=True)
    urls = _read_urls(proc, _STARTUP_TIMEOUT)
    if len(urls) < 2:
        _stop_process(proc)
        errors.seek(0)
        lines = errors.read().decode("utf-8", "replace").strip().splitlines()
        errors.close()
        raise VisualizationError(
            f"the meshcat server did not start ({lines[-1] if lines else 'no output'}); "
            "check that meshcat, tornado and pyzmq are installed")
    errors.close()  # the server keeps its own handle
    return proc, urls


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
    proc, urls = _start_server(first)
    window = None
    try:
        window = _LiveWindow(urls["zmq_url"], urls["web_url"])
        scene = ArmScene(robot, mc.Visualizer(window=window), meshes=meshes)
        targets = frame_run(scene, result)
        scene.set_configuration(result.q[0])
        scene.set_target(targets[0])
    except BaseException:
        if window is not None:
            window.close()
        _stop_process(proc)
        raise
    viewer = LiveViewer(proc, window, scene)
    print(f"meshcat viewer of {robot.name} ({result.controller}): open {viewer.url}", flush=True)
    if open_browser:
        import webbrowser

        webbrowser.open(viewer.url, new=2)
    viewer.start(result, speed=speed, fps=fps, loop=loop, wait_for_browser=wait_for_browser)
    return viewer
