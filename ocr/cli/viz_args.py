"""The visualisation options of the command line (``--viz``, ``--html``, ``--speed``,
``--port``) and what they do for one run."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from ocr.exceptions import VisualizationError

if TYPE_CHECKING:
    from ocr.robots import RobotModel
    from ocr.sim import SimResult

__all__ = ["add_viz_arguments", "check_port", "positive_speed", "visualize_from_args"]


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


def add_viz_arguments(parser: argparse.ArgumentParser, *, live_flag: bool = True) -> None:
    """Add ``--html FILE``, ``--speed S``, ``--port P`` and (with ``live_flag``) ``--viz``.

    ``ocr replay`` serves live unless ``--html`` is given, so it has no ``--viz`` flag.
    """
    group = parser.add_argument_group("visualisation (meshcat)")
    if live_flag:
        group.add_argument("--viz", action="store_true", help="show the run live in the browser "
                           "(serves on 127.0.0.1 until Ctrl-C)")
    group.add_argument("--html", metavar="FILE",
                       help="write a standalone HTML recording of the run (no server needed)")
    group.add_argument("--html-any-mesh", action="store_true", help="embed in --html every mesh "
                       "the URDF names, even outside its folder and packages (default: skipped)")
    group.add_argument("--speed", type=positive_speed, default=1.0, metavar="S",
                       help="playback speed relative to real time (default 1)")
    group.add_argument("--port", type=check_port, metavar="P",
                       help="first port to try for the live viewer (default 7000; the next free "
                       "one if taken)")


def visualize_from_args(args: argparse.Namespace, robot: RobotModel, result: SimResult
                        ) -> None:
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
