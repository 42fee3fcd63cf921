"""``ocr replay``: show a saved run in meshcat, live in the browser or as an HTML recording."""

from __future__ import annotations

import argparse
from pathlib import Path

from ocr.exceptions import ResultsError
from ocr.viz import check_port, positive_speed

__all__ = ["register", "robot_for_result"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``replay`` subcommand."""
    p = sub.add_parser(
        "replay", help="show saved results in meshcat (live in the browser, or --html FILE)",
        description="Replay a run of a results folder: served live on 127.0.0.1 (until Ctrl-C) "
        "or written as a standalone HTML recording with --html.")
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="folder written by `ocr run`")
    p.add_argument("--controller", metavar="NAME",
                   help="which run to show (needed when the folder holds several)")
    p.add_argument("--html", metavar="FILE", help="write an HTML recording instead of serving")
    p.add_argument("--html-any-mesh", action="store_true", help="embed in --html every mesh the "
                   "URDF names, even outside its folder and packages (default: skipped)")
    p.add_argument("--speed", type=positive_speed, default=1.0, metavar="S",
                   help="playback speed relative to real time (default 1)")
    p.add_argument("--port", type=check_port, metavar="P",
                   help="first port to try (default 7000; the next free one if taken)")
    p.add_argument("--loop", action="store_true", help="replay forever in the live viewer")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --html file")
    p.set_defaults(func=cmd_replay)


def robot_for_result(meta: dict, results_dir: Path | None = None):
    """Reload the :class:`~ocr.robots.RobotModel` a run used, from its ``meta``.

    Uses ``meta["robot"]`` (built-in name or URDF path; a relative path that does not exist is
    also looked up in ``results_dir``), ``"frame"``, ``"axes"`` and ``"lock"``. An empty lock
    with joints recorded in ``"locked"`` means the built-in's default locks were used.

    Raises:
        ResultsError: the metadata names no robot.
    """
    from ocr.robots import load_robot

    name = meta.get("robot")
    if not name:
        raise ResultsError("the run's metadata names no robot; replay needs results written by "
                           "`ocr run` (meta key 'robot')")
    ref: str | Path = str(name)
    path = Path(ref)
    if results_dir is not None and (path.suffix or "/" in str(name)) and not path.is_absolute():
        if not path.exists() and (results_dir / path).exists():
            ref = results_dir / path
    lock = meta.get("lock")
    if isinstance(lock, dict) and lock:
        lock = {str(k): float(v) for k, v in lock.items()}
    elif isinstance(lock, list) and lock:
        lock = [str(k) for k in lock]
    else:
        lock = None if meta.get("locked", True) else {}
    return load_robot(ref, frame=meta.get("frame"), axes=meta.get("axes"), lock=lock)


def _pick(results: dict, wanted: str | None, folder: Path):
    names = list(results)
    if wanted is not None:
        if wanted not in results:
            raise ResultsError(f"{folder} has no run of controller {wanted!r}; it holds "
                               f"{', '.join(names)}")
        return results[wanted]
    if len(names) != 1:
        raise ResultsError(f"{folder} holds {len(names)} runs ({', '.join(names)}); choose one "
                           "with --controller NAME")
    return results[names[0]]


def cmd_replay(args: argparse.Namespace) -> int:
    from ocr.experiments.results import read_results
    from ocr.viz import visualize_from_args

    folder = Path(args.results_dir)
    if not folder.is_dir():
        raise ResultsError(f"results folder {folder} does not exist; give the --out folder of "
                           "`ocr run`")
    result = _pick(read_results(folder), args.controller, folder)
    robot = robot_for_result(result.meta, folder)
    args.viz = not args.html
    visualize_from_args(args, robot, result)
    return 0
