"""Output locations checked before the work: a long run must not fail at the end because its
results folder or recording cannot be written."""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from ocr.exceptions import ResultsError

__all__ = ["check_output_file", "probe_folder"]


def _nearest_existing(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path(path.anchor or ".")


def probe_folder(path: str | os.PathLike, what: str = "--out") -> Path:
    """Check that ``path`` (a folder to create, or an existing one) can be written: the nearest
    existing ancestor must be a folder in which a file can be created (a real probe: it also
    catches read-only mounts, which permission bits do not show).

    Raises:
        ResultsError: the folder, or the one it would be created in, is not writable.
    """
    target = Path(path).absolute()
    base = _nearest_existing(target)
    if not base.is_dir():
        raise ResultsError(f"{what} {target}: {base} is a file, not a folder; choose another "
                           "location")
    try:
        _probe(base)
    except OSError as exc:
        raise ResultsError(f"{what} {target}: cannot write in {base} ({exc.strerror or exc}); "
                           "choose a writable location") from None
    return target


def _probe(folder: Path) -> None:
    """Create a file in ``folder`` and remove it: an unnamed one where the system can (Linux
    ``O_TMPFILE``: nothing is left behind even if the process is killed), else a named one."""
    flag = getattr(os, "O_TMPFILE", 0)
    if flag:
        try:
            os.close(os.open(folder, flag | os.O_WRONLY | os.O_CLOEXEC, 0o600))
            return
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL):
                raise
    handle, probe = tempfile.mkstemp(prefix=".ocr-probe-", dir=folder)
    os.close(handle)
    os.unlink(probe)


def _within(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except (ValueError, OSError):
        return False
    return True


def check_output_file(path: str | os.PathLike, *, overwrite: bool = False,
                      what: str = "--html", results_dir: str | os.PathLike | None = None
                      ) -> Path:
    """Check before the work that a file can be written at ``path``: its folder exists and is
    writable, it does not exist unless ``overwrite``, and it is not inside ``results_dir`` (a
    results folder, which holds only ocr's files).

    Raises:
        ResultsError: one line naming the problem and the way out.
    """
    target = Path(path).absolute()
    if target.is_dir():
        raise ResultsError(f"{what} {target} is a folder; give a file name")
    if results_dir is not None and _within(target, Path(results_dir).absolute()):
        raise ResultsError(f"{what} {target} is inside the results folder {results_dir}, whose "
                           "files are ocr's (and replaced as a whole); write it elsewhere")
    if target.exists() and not overwrite:
        raise ResultsError(f"{what} {target} exists; pass --overwrite to replace it")
    if not target.parent.is_dir():
        raise ResultsError(f"{what} {target}: the folder {target.parent} does not exist; "
                           "create it first")
    probe_folder(target.parent, what)
    return target
