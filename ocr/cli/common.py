"""Arguments shared by subcommands: which robot, which frame, which task axes."""

from __future__ import annotations

import argparse
import math

from ocr.exceptions import RobotError
from ocr.robots import RobotModel, RobotRef
from ocr.safe_paths import short_repr

__all__ = ["add_robot_arguments", "parse_floats", "parse_lock", "positive_int", "robot_from_args",
           "robot_ref_from_args"]


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """ROBOT positional plus --frame, --axes, --lock, --gravity."""
    parser.add_argument("robot", metavar="ROBOT|URDF",
                        help="built-in name (see `ocr robots`) or path to a URDF file")
    parser.add_argument("--frame", help="end-effector frame (default: the robot's, or the "
                        "frame at the end of the longest chain)")
    parser.add_argument("--axes", help="task axes, a subset of xyz (e.g. xz)")
    parser.add_argument("--lock", metavar="JOINT[=VALUE],...",
                        help="joints to lock, comma-separated, at VALUE rad/m (default 0); "
                        "'none' locks nothing")
    parser.add_argument("--gravity", metavar="GX,GY,GZ", help="gravity [m/s^2], default 0,0,-9.81")


def parse_lock(text: str | None) -> dict[str, float] | None:
    """Parse ``--lock`` text into a joint-to-value mapping (None keeps the robot's default).

    Raises:
        RobotError: a value that is not a finite number.
    """
    if text is None:
        return None
    if text.strip().lower() in ("", "none"):
        return {}
    locks: dict[str, float] = {}
    for item in text.split(","):
        name, _, value = item.strip().partition("=")
        try:
            locks[name] = float(value) if value else 0.0
        except ValueError:
            locks[name] = math.nan
        if not math.isfinite(locks[name]):
            raise RobotError(f"--lock {item!r}: {value!r} is not a finite number; "
                             "write JOINT=VALUE, e.g. --lock finger=0.01") from None
    return locks


def parse_floats(text: str, what: str, count: int) -> list[float]:
    """``count`` numbers from comma- or space-separated text, or a one-line RobotError."""
    try:
        values = [float(t) for t in text.replace(",", " ").split()]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise RobotError(f"{what} {short_repr(text)} needs {count} numbers separated by commas "
                         "(finite)")
    return values


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive whole number")
    return value


def robot_ref_from_args(args: argparse.Namespace) -> RobotRef:
    """The robot the arguments name (ROBOT, --frame, --axes, --lock, --gravity)."""
    gravity = parse_floats(args.gravity, "--gravity", 3) if args.gravity else None
    return RobotRef.create(args.robot, frame=args.frame, axes=args.axes,
                           lock=parse_lock(args.lock), gravity=gravity)


def robot_from_args(args: argparse.Namespace) -> RobotModel:
    """Load the robot the arguments name."""
    return robot_ref_from_args(args).load()
