"""Arguments shared by subcommands: which robot, which frame, which task axes."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence

from ocr.exceptions import RobotError
from ocr.robots import RobotModel, RobotRef
from ocr.safe_paths import short_repr

__all__ = ["LIST_OPTIONS", "add_robot_arguments", "join_number_values", "parse_floats",
           "parse_lock", "positive_int", "robot_from_args", "robot_ref_from_args"]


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
    parser.add_argument("--gravity", metavar="GX,GY,GZ", help="gravity [m/s^2], comma- or "
                        "space-separated, e.g. --gravity 0,0,-9.81 or --gravity 0 0 -9.81 "
                        "(the default)")


LIST_OPTIONS = ("--q0", "--gravity")
"""Options that take a list of numbers, comma- or space-separated (``--q0 -0.1 0.2``)."""

_NUMBERS = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?"
                      r"(,[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*,?|[-+]?(nan|inf)",
                      re.IGNORECASE)
_NEGATIVE = re.compile(r"-(\d|\.\d|nan|inf)", re.IGNORECASE)


def join_number_values(argv: Sequence[str]) -> list[str]:
    """The command line with number values that argparse would take for options glued to
    their option (``--q0 -0.1,0.2`` → ``--q0=-0.1,0.2``).

    argparse reads a token that starts with ``-`` as an option unless it is a plain negative
    number (``-1``, ``-0.5``): ``--q0 -0.1,0.2`` or ``--torque-limit -1e3`` would fail with
    "expected one argument". Any ``--option`` followed by a negative number (or a list of
    them) takes it as its value; the options of :data:`LIST_OPTIONS` also take every number
    token that follows (``--gravity 0 0 -9.81`` → ``--gravity=0 0 -9.81``). No positional
    argument of ocr is a number, so nothing else can be meant.
    """
    out: list[str] = []
    tokens = list(argv)
    i = 0
    while i < len(tokens):
        token = tokens[i]
        i += 1
        if not token.startswith("--") or "=" in token or token == "--":
            out.append(token)
            continue
        values: list[str] = []
        if token in LIST_OPTIONS:
            while i < len(tokens) and _NUMBERS.fullmatch(tokens[i]):
                values.append(tokens[i])
                i += 1
        elif i < len(tokens) and _NEGATIVE.match(tokens[i]) and _NUMBERS.fullmatch(tokens[i]):
            values.append(tokens[i])
            i += 1
        out.append(f"{token}={' '.join(values)}" if values else token)
    return out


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
        raise RobotError(f"{what} {short_repr(text)} needs {count} numbers (finite), comma- or "
                         f"space-separated (e.g. {what} {','.join(['0'] * count)})")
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
                           lock=parse_lock(args.lock), gravity=gravity,
                           task=getattr(args, "task", None))


def robot_from_args(args: argparse.Namespace) -> RobotModel:
    """Load the robot the arguments name."""
    return robot_ref_from_args(args).load()
