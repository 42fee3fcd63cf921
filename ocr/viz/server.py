"""The local meshcat server process, bound to 127.0.0.1, and the client window that talks to it.

meshcat 0.3.2's ``meshcat-server`` serves its web page with tornado's ``app.listen(port)``, which
binds every interface, and takes no host option. ocr starts its own small server process instead,
built on meshcat's ``ZMQWebSocketBridge`` but listening on 127.0.0.1 only (the HTTP/WebSocket
port, next free one from the one asked for, and the ZeroMQ port, chosen by the system). The
server runs in its own session (a Ctrl-C in the terminal is the parent's to handle) and exits
within a second once its parent process is gone, however the parent ended; ``/`` redirects a
browser to the viewer page ``/static/``. Only requests whose ``Host`` is 127.0.0.1, localhost or
[::1] are answered (others get 403), so a web page cannot reach the scene by DNS rebinding.
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from ocr.exceptions import VisualizationError

__all__ = ["DEFAULT_PORT", "HOST", "LiveWindow", "host_allowed", "start_server", "stop_process"]

HOST = "127.0.0.1"
DEFAULT_PORT = 7000
_PORT_ATTEMPTS = 100
_STARTUP_TIMEOUT = 30.0  # [s]
_REPLY_TIMEOUT = 10.0  # [s]


def _server_main(argv: list[str] | None = None) -> None:
    """Entry point of the server process: meshcat's bridge bound to the loopback interface."""
    import argparse

    import tornado.ioloop
    import tornado.web
    import zmq
    from meshcat.servers import zmqserver

    from ocr.lifecycle import watch_parent

    parser = argparse.ArgumentParser(prog="ocr-meshcat-server")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument("--parent", type=int, help="exit soon after this process is gone")
    args = parser.parse_args(argv)
    if args.parent is not None:  # in its own session: no SIGHUP, no Ctrl-C from the terminal
        watch_parent(args.parent)

    def refuse_foreign_host(handler: tornado.web.RequestHandler) -> None:
        if not host_allowed(handler.request.headers.get("Host", ""),
                            handler.request.connection.stream.socket.getsockname()[1]  # type: ignore[union-attr]
                            ):
            raise tornado.web.HTTPError(403, "Host not allowed")  # DNS rebinding

    class StaticHandler(zmqserver.StaticFileHandlerNoCache):
        def prepare(self) -> None:
            refuse_foreign_host(self)

    class RootHandler(zmqserver.WebSocketHandler):
        """``/``: the viewer's WebSocket, and a redirect to the viewer page for a browser."""

        async def get(self, *args, **kwargs) -> None:
            refuse_foreign_host(self)
            if self.request.headers.get("Upgrade", "").lower() != "websocket":
                self.redirect("/static/")
                return
            await super().get(*args, **kwargs)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def __init__(self, port: int) -> None:  # replaces the base one, which binds 0.0.0.0
            self.host = HOST
            self.websocket_pool: set = set()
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

        def make_app(self):
            return tornado.web.Application([
                (r"/static/(.*)", StaticHandler,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", RootHandler, {"bridge": self})])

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


_LOCAL_NAMES = ("127.0.0.1", "localhost", "[::1]")


def host_allowed(host: str, port: int) -> bool:
    """Whether a request's ``Host`` header names this machine's loopback server (``127.0.0.1``,
    ``localhost`` or ``[::1]``, with this port or none): a page of another site that rebinds
    its name to 127.0.0.1 sends its own name and is refused."""
    host = host.strip().lower()
    return any(host in (name, f"{name}:{port}") for name in _LOCAL_NAMES)


def _read_urls(proc: subprocess.Popen, timeout: float) -> dict[str, str]:
    """The ``zmq_url=`` and ``web_url=`` lines the server prints when it is ready."""
    urls: dict[str, str] = {}
    buffer = b""
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        stdout = proc.stdout
        assert stdout is not None  # started with stdout=PIPE
        sel.register(stdout, selectors.EVENT_READ)
        while len(urls) < 2 and time.monotonic() < deadline:
            if not sel.select(timeout=0.1):
                if proc.poll() is not None:
                    break
                continue
            chunk = os.read(stdout.fileno(), 4096)
            if not chunk:
                break
            buffer += chunk
            *lines, buffer = buffer.split(b"\n")
            for line in lines:
                key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    urls[key] = value
    return urls


def stop_process(proc: subprocess.Popen) -> None:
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


class LiveWindow:
    """A meshcat window speaking ZeroMQ to the server, with timeouts and a lock."""

    web_url: str

    def __init__(self, zmq_url: str, web_url: str) -> None:
        import umsgpack
        import zmq

        self._zmq, self._pack = zmq, umsgpack.packb
        self.web_url, self.zmq_url = web_url, zmq_url
        self._context: Any = zmq.Context.instance()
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

    def send(self, command: Any) -> None:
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


def start_server(port: int) -> tuple[subprocess.Popen, dict[str, str]]:
    package_root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    errors = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", "from ocr.viz.server import _server_main; _server_main()",
         "--port", str(port), "--parent", str(os.getpid())],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=errors, env=env,
        start_new_session=True)
    urls = _read_urls(proc, _STARTUP_TIMEOUT)
    if len(urls) < 2:
        stop_process(proc)
        errors.seek(0)
        lines = errors.read().decode("utf-8", "replace").strip().splitlines()
        errors.close()
        raise VisualizationError(
            f"the meshcat server did not start ({lines[-1] if lines else 'no output'}); "
            "check that meshcat, tornado and pyzmq are installed")
    errors.close()  # the server keeps its own handle
    return proc, urls


