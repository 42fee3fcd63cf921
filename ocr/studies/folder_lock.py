"""One writer per results folder: an exclusive OS file lock (``flock``) on ``<folder>/.ocr.lock``.

The kernel releases the lock when the holding process ends, however it ends (a crash or SIGKILL
never leaves a stale lock behind). The file holds the PID of the holder, so that a second writer
can say which process to wait for.
"""

from __future__ import annotations

import os
from pathlib import Path

from ocr.exceptions import ResultsError
from ocr.safe_paths import open_no_follow

__all__ = ["LOCK_FILE", "FolderLock"]

LOCK_FILE = ".ocr.lock"


def _holder(fd: int) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 64).decode("ascii", "replace").strip()
    except OSError:
        return "another process"
    return f"PID {text}" if text.isdigit() else "another process"


class FolderLock:
    """An exclusive lock on a folder, taken by :meth:`acquire` (or ``with``), never waiting.

    Args:
        folder: The folder (it must exist).
        what: What the folder is, for the message (e.g. ``"study results folder"``).

    Raises:
        ResultsError: (from :meth:`acquire`) another process holds the lock, or the lock file
            cannot be created.
    """

    def __init__(self, folder: str | os.PathLike, what: str = "results folder") -> None:
        self.folder, self.what = Path(folder), what
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        """Take the lock or refuse at once; returns self."""
        import fcntl

        if self._fd is not None:
            return self
        path = self.folder / LOCK_FILE
        try:  # never through a symbolic link planted in the folder, never a FIFO
            fd = open_no_follow(path, os.O_RDWR | os.O_CREAT, f"a {self.what}", ResultsError)
        except OSError as exc:
            raise ResultsError(f"cannot lock {self.folder} ({exc.strerror}); check its "
                               "permissions or choose another --out") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _holder(fd)
            os.close(fd)
            raise ResultsError(f"{self.folder} is in use by {holder} (another ocr writing this "
                               f"{self.what}); wait for it to finish, or choose another --out"
                               ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        self._fd = fd
        return self

    def release(self) -> None:
        """Release the lock (idempotent); the file stays, empty of meaning."""
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
