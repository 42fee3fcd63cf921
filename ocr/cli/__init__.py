"""Command-line interface: ``ocr SUBCOMMAND ...``.

Every subcommand lives in a module of this package exposing ``register(subparsers)``; errors of
the library (:class:`ocr.OcrError`) become a one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from ocr.exceptions import OcrError

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``ocr`` argument parser with every subcommand registered."""
    from ocr._version import __version__
    from ocr.cli import (
        controller_commands,
        experiment_commands,
        robot_commands,
        study_commands,
        viz_commands,
    )

    parser = argparse.ArgumentParser(
        prog="ocr",
        description="On-line optimal control of robot arms for Cartesian tracking, "
        "without inverse kinematics.",
    )
    parser.add_argument("--version", action=_VersionAction, version=f"ocr {__version__}",
                        help="show the version and whether the compiled backend is available")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in (robot_commands, controller_commands, experiment_commands, viz_commands,
                   study_commands):
        module.register(sub)
    return parser


class _VersionAction(argparse.Action):
    """``--version``: the version, then one line on the compiled backend (ocr.backend)."""

    def __init__(self, option_strings: Sequence[str], version: str,
                 dest: str = argparse.SUPPRESS, default: object = argparse.SUPPRESS,
                 help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)
        self.version = version

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from ocr.backend import describe

        print(f"{self.version}\n{describe()}")
        parser.exit()


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line, ``ocr: warning: ...``, without the source location."""
    print(f"ocr: warning: {message}", file=sys.stderr if file is None else file)


def _shorten(text: str, limit: int = 1000) -> str:
    """A message of at most about ``limit`` characters: its start and its end (the way out)."""
    if len(text) <= limit:
        return text
    return f"{text[:limit * 2 // 3]} ... ({len(text)} characters) ... {text[-limit // 3:]}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 1 a failed check, 2 bad input)."""
    from ocr.cli.common import join_number_values

    parser = build_parser()
    args = parser.parse_args(join_number_values(sys.argv[1:] if argv is None else argv))
    from ocr.lifecycle import terminate_like_interrupt

    terminate_like_interrupt()  # SIGTERM/SIGHUP clean up (workers, servers) like Ctrl-C
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return int(args.func(args) or 0)
    except OcrError as exc:
        print(f"ocr: error: {_shorten(' '.join(str(exc).split()))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ocr: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `ocr ... | head`: the reader left; exit quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
