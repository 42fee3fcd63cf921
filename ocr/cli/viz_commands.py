"""``ocr replay``: show a saved run in meshcat, live in the browser or as an HTML recording."""

from __future__ import annotations

import argparse
from pathlib import Path

from ocr.cli.viz_args import add_viz_arguments
from ocr.exceptions import ResultsError

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``replay`` subcommand."""
    p = sub.add_parser(
        "replay", help="show saved results in meshcat (live in the browser, or --html FILE)",
        description="Replay a run of a results folder: served live on 127.0.0.1 (until Ctrl-C) "
        "or written as a standalone HTML recording with --html.")
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="folder written by `ocr run`")
    p.add_argument("--controller", metavar="NAME",
                   help="which run to show (needed when the folder holds several)")
    add_viz_arguments(p, live_flag=False)  # live unless --html
    p.add_argument("--loop", action="store_true", help="replay forever in the live viewer")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --html file")
    p.set_defaults(func=cmd_replay)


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
    from ocr.cli.viz_args import visualize_from_args
    from ocr.experiments.results import read_results, robot_ref_of

    folder = Path(args.results_dir)
    if not folder.is_dir():
        raise ResultsError(f"results folder {folder} does not exist; give the --out folder of "
                           "`ocr run`")
    result = _pick(read_results(folder), args.controller, folder)
    if args.html:  # before the robot is loaded and the recording made
        from ocr.experiments.outputs import check_output_file

        check_output_file(args.html, overwrite=args.overwrite, results_dir=folder)
    robot = robot_ref_of(result.meta, folder).load()
    args.viz = not args.html
    visualize_from_args(args, robot, result)
    return 0
