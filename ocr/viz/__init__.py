"""Visualisation in meshcat: live in the browser (:mod:`ocr.viz.live`) or as a standalone HTML
recording (:mod:`ocr.viz.recording`), both drawing the scene of :mod:`ocr.viz.scene`.

meshcat is imported only when something is drawn, so importing this package is cheap.
"""

from __future__ import annotations

import argparse
import math

from ocr.exceptions import VisualizationError

__all__ = ["ArmScene", "LiveViewer", "add_viz_arguments", "check_port", "positive_speed",
           "serve", "task_to_world", "visualize_from_args", "write_html"]

_LAZY = {"ArmScene": "scene", "task_to_world": "scene", "LiveViewer": "live", "serve": "live",
         "write_html": "recording"}


def __getattr__(name: str):
    """Lazy access to the drawing API (keeps meshcat and tornado out of ``import ocr.viz``)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"ocr.viz.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'ocr.viz' has no attribute {name!r}")


def positive_speed(text: str) -> float:
    """argparse type of ``--speed``: a positive finite number."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number (e.g. 0.5 for half "
                                         "speed)")
    return value


def check_port(text: str) -> int:
    """argparse type of ``--port``: an integer in 1..65535."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number in 1..65535")
    return value


def add_viz_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--viz``, ``--html FILE``, ``--speed S`` and ``--port P`` to a subcommand."""
    group = parser.add_argument_group("visualisation (meshcat)")
    group.add_argument("--viz", action="store_true",
                       help="show the run live in the browser (serves on 127.0.0.1 until Ctrl-C)")
    group.add_argument("--html", metavar="FILE",
                       help="write a standalone HTML recording of the run (no server needed)")
    group.add_argument("--html-any-mesh", action="store_true", help="embed in --html every mesh "
                       "the URDF names, even outside its folder and packages (default: skipped)")
    group.add_argument("--speed", type=positive_speed, default=1.0, metavar="S",
                       help="playback speed relative to real time (default 1)")
    group.add_argument("--port", type=check_port, metavar="P",
                       help="first port to try for --viz (default 7000; next free one if taken)")


def visualize_from_args(args: argparse.Namespace, robot, result) -> None:
    """Do what ``--viz``/``--html`` ask for one run: write the recording, then serve live.

    ``--html`` refuses to replace a file unless ``args.overwrite`` is set. ``--viz`` blocks until
    Ctrl-C, which ends it normally.

    Args:
        args: Parsed arguments of a parser given :func:`add_viz_arguments`.
        robot: The :class:`~ocr.robots.RobotModel` the run used.
        result: The :class:`~ocr.sim.SimResult`.

    Raises:
        ResultsError: the HTML file exists (no ``--overwrite``) or cannot be written.
        VisualizationError: meshcat is missing or the viewer cannot start.
    """
    speed = getattr(args, "speed", 1.0) or 1.0
    html = getattr(args, "html", None)
    if html:
        from ocr.viz.recording import write_html

        path = write_html(robot, result, html, speed=speed,
                          overwrite=bool(getattr(args, "overwrite", False)),
                          any_mesh=bool(getattr(args, "html_any_mesh", False)))
        print(f"wrote {path} (open it in a browser)")
    if getattr(args, "viz", False):
        from ocr.viz.live import serve

        viewer = serve(robot, result, port=getattr(args, "port", None), speed=speed,
                       wait_for_browser=True, loop=bool(getattr(args, "loop", False)))
        print("playback starts when the page is opened; press Ctrl-C to stop the viewer")
        viewer.block()
        if viewer.error is not None:
            raise VisualizationError(f"the live viewer failed: {viewer.error}")
