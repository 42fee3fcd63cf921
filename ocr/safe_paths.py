"""What ocr reads and writes, kept inside its folders (see docs/safety.md).

* :func:`check_name` refuses a name from a file (an experiment's or a study's) that would leave
  its results folder when used as a path: ``/abs``, ``..``, separators, NUL, control characters.
* :func:`inside` resolves a file name read from a file (``summary.json``) inside its folder.
* :func:`read_regular` reads a file the user named, refusing a FIFO, device or folder before it
  can block (opened non-blocking, checked with ``fstat``).
* :func:`open_no_follow` opens a file inside a folder ocr owns without following a symbolic
  link planted there.
* :func:`short_repr` shortens a value for an error message.
* :func:`guard_cell` / :func:`unguard_cell` keep a CSV cell from being run as a spreadsheet
  formula, and take the guard back off when ocr reads the file.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path, PurePosixPath

from ocr.exceptions import OcrError

__all__ = ["MAX_REPR", "check_name", "guard_cell", "inside", "open_no_follow", "read_regular",
           "short_repr", "unguard_cell"]

MAX_REPR = 80
"""Characters of a value shown in an error message (the rest is elided)."""


def short_repr(value: object, limit: int = MAX_REPR) -> str:
    """``repr(value)``, cut to about ``limit`` characters with the full length said.

    Args:
        value: Anything (a huge list is shortened before its whole repr is built).
        limit: Characters kept.
    """
    if isinstance(value, (list, tuple)) and len(value) > limit:
        head = repr(type(value)(value[:limit // 4]))
        return f"{head[:limit]}... ({len(value)} items)"
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def check_name(name: str, what: str, error: type[OcrError] = OcrError) -> str:
    """A name from a file that becomes one path component (``results/<name>``), checked.

    Args:
        name: The name.
        what: What it is, for the message (e.g. ``"study.toml: name"``).
        error: The exception class to raise.

    Returns:
        The name.

    Raises:
        error: empty, ``.``/``..``, holding ``/``, ``\\``, NUL or another control character.
    """
    bad = (not name or name in (".", "..") or "/" in name or "\\" in name
           or any(ord(c) < 32 or ord(c) == 127 for c in name))
    if bad:
        raise error(f"{what} {short_repr(name)} cannot be a folder name (no '/', '\\', '..', "
                    "NUL or control characters); use letters, digits, '-' and '_'")
    return name


def inside(folder: Path, rel: object, what: str, error: type[OcrError] = OcrError) -> Path:
    """``folder / rel`` for a relative file name read from a file in ``folder``.

    Raises:
        error: ``rel`` is not a string, is absolute, has ``..``, a backslash or NUL.
    """
    if not isinstance(rel, str) or not rel or "\0" in rel or "\\" in rel:
        raise error(f"{what} names the file {short_repr(rel)}, which is not a plain file name "
                    f"inside {folder}; the folder was edited: rerun to rewrite it")
    parts = PurePosixPath(rel).parts
    if PurePosixPath(rel).is_absolute() or any(p == ".." for p in parts):
        raise error(f"{what} names {short_repr(rel)}, outside {folder}; a folder may only name "
                    "files inside itself: rerun to rewrite it")
    return folder.joinpath(*parts)


def read_regular(path: str | os.PathLike, what: str, error: type[OcrError] = OcrError,
                 limit: int | None = None) -> bytes:
    """The bytes of a regular file; a FIFO, device or folder is refused without blocking.

    Args:
        path: The file (a symbolic link to a regular file is fine: the user named it).
        what: What it is, for the message.
        error: The exception class to raise.
        limit: Read at most ``limit + 1`` bytes (the caller checks the size).

    Raises:
        error: not a regular file. OSError: it cannot be opened or read.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file (a FIFO or device)"
            raise error(f"{what} {path} is {kind}; give a regular file")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as stream:
            return stream.read() if limit is None else stream.read(limit + 1)
    finally:
        os.close(fd)


def open_no_follow(path: Path, flags: int, what: str, error: type[OcrError] = OcrError,
                   mode: int = 0o644) -> int:
    """``os.open`` of a file inside a folder ocr writes, never through a symbolic link, never
    blocking on a FIFO: only a regular file (or a new one) is opened.

    Raises:
        error: ``path`` is a symbolic link or not a regular file. OSError: other failures.
    """
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EMLINK) or os.path.islink(path):
            raise error(f"{path} is a symbolic link; ocr does not follow links inside {what}: "
                        "remove it or choose another --out") from None
        if exc.errno == errno.ENXIO:  # a FIFO opened for writing with no reader
            raise error(f"{path} is not a regular file; ocr does not use it in {what}: remove "
                        "it or choose another --out") from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise error(f"{path} is not a regular file; ocr does not use it in {what}: remove it or "
                    "choose another --out")
    os.set_blocking(fd, True)
    return fd


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def _is_formula(text: str) -> bool:
    if not text.startswith(_FORMULA_START):
        return False
    try:
        float(text)
    except ValueError:
        return True
    return False  # a number such as -0.5 is not executed


def guard_cell(text: str) -> str:
    """A CSV cell a spreadsheet will not execute: text starting with ``=``, ``+``, ``-``, ``@``,
    a tab or a carriage return (but a number) gets a leading apostrophe (:func:`unguard_cell`
    takes it back off; text already starting with apostrophes before such a character gets one
    more, so that every value round-trips)."""
    return "'" + text if _is_formula(text.lstrip("'")) else text


def unguard_cell(text: str) -> str:
    """The value :func:`guard_cell` was given."""
    return text[1:] if text.startswith("'") and _is_formula(text.lstrip("'")) else text
