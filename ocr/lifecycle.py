"""Process lifecycle: children that die with their parent, SIGTERM/SIGHUP handled like Ctrl-C,
and saves that a second Ctrl-C does not cut short.

* :func:`watch_parent` runs in a child process (a study worker, the meshcat server): a daemon
  thread polls ``os.getppid()`` and ends the process within :data:`POLL_INTERVAL` seconds once
  the parent is gone, however it ended (SIGKILL included: the child is re-parented, its parent
  PID changes).
* :func:`terminate_like_interrupt` makes SIGTERM and SIGHUP raise :class:`KeyboardInterrupt`
  in the main thread, so that they clean up (workers, servers, partial results) like Ctrl-C.
* :func:`saving` wraps a save: a Ctrl-C during it says, in one line, that the save goes on,
  and is delivered once the save is done.
* :func:`make_scratch` makes a hidden ``.ocr-<pid>-*`` staging folder holding a marker file
  (:data:`SCRATCH_MARKER`, ocr's own format); :func:`clean_stale_scratch` removes those that a
  process killed while saving left behind (their owner gone), and nothing else: a folder without
  the marker (a user's ``.ocr-cache``, say) is never touched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

__all__ = ["POLL_INTERVAL", "SCRATCH_MARKER", "SCRATCH_PREFIX", "clean_stale_scratch",
           "make_scratch", "process_start_time", "saving", "scratch_prefix",
           "terminate_like_interrupt", "watch_parent"]

POLL_INTERVAL = 0.5
"""Seconds between two checks of the parent PID."""
SCRATCH_PREFIX = ".ocr-"
"""Prefix of the hidden temporary folders in which results are staged."""
_INIT_PREFIX = ".ocr~"  # a staging folder before its marker is written
SCRATCH_MARKER = ".ocr-scratch.json"
"""File inside a staging folder that proves ocr made it: ``{"ocr_scratch": 1, "pid": PID}``."""
_saving_depth = 0


def _watch(parent: int, interval: float, exit_code: int) -> None:
    while True:
        threading.Event().wait(interval)
        if os.getppid() != parent:
            os._exit(exit_code)  # no clean-up: the parent that would use the results is gone


def watch_parent(parent: int | None = None, interval: float = POLL_INTERVAL,
                 exit_code: int = 70) -> threading.Thread:
    """End this process soon after its parent process ends (call it in the child).

    Picklable (a module-level function), so it can be the ``initializer`` of a process pool.

    Args:
        parent: The parent's PID (default ``os.getppid()`` now); if it is already gone, this
            process exits at the first check.
        interval: Seconds between checks.
        exit_code: Exit status when the parent is gone.

    Returns:
        The (daemon) watching thread.
    """
    parent = os.getppid() if parent is None else int(parent)
    thread = threading.Thread(target=_watch, args=(parent, interval, exit_code),
                              name="ocr-parent-watch", daemon=True)
    thread.start()
    return thread


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def terminate_like_interrupt() -> None:
    """Make SIGTERM and SIGHUP raise KeyboardInterrupt (call in the main thread of the CLI).

    Signals whose handler is not the default one (e.g. ignored by ``nohup``) are left alone.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None and signal.getsignal(sig) is signal.SIG_DFL:
            signal.signal(sig, _interrupt)


@contextlib.contextmanager
def saving(what: str = "the results") -> Iterator[None]:
    """Finish the enclosed save even if Ctrl-C (or SIGTERM/SIGHUP) comes during it.

    The first such signal during the save prints one line (``ocr: saving ..., please wait``)
    and is re-raised as KeyboardInterrupt once the save is done; without a signal nothing
    changes. Outside the main thread this is a no-op (signals are delivered there only).

    Args:
        what: What is being saved, for the message.
    """
    global _saving_depth
    if threading.current_thread() is not threading.main_thread() or _saving_depth:
        yield  # another thread (signals go to the main one), or inside an outer save
        return
    received: list[int] = []

    def hold(signum, frame) -> None:
        if not received:
            print(f"ocr: saving {what}, please wait (interrupting when done)", file=sys.stderr,
                  flush=True)
        received.append(signum)

    sigs = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None))
            if s is not None]
    previous = {s: signal.signal(s, hold) for s in sigs}
    _saving_depth += 1
    try:
        yield
    finally:
        _saving_depth -= 1
        for s, handler in previous.items():
            signal.signal(s, handler)
    if received:
        raise KeyboardInterrupt(signal.Signals(received[0]).name)


_START = time.time()


def process_start_time() -> float:
    """When this process started (epoch seconds; Linux: from /proc, else when ocr was imported)."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            ticks = int(f.read().rsplit(")", 1)[1].split()[19])  # field 22: starttime
        with open("/proc/stat", encoding="ascii") as f:
            boot = next(int(line.split()[1]) for line in f if line.startswith("btime "))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return _START


def scratch_prefix() -> str:
    """The prefix of this process's staging folders: ``.ocr-<pid>-``."""
    return f"{SCRATCH_PREFIX}{os.getpid()}-"


def make_scratch(parent: str | os.PathLike) -> Path:
    """A new staging folder ``.ocr-<pid>-*`` in ``parent``, with the marker that lets a later
    :func:`clean_stale_scratch` remove it if this process dies before it does.

    Raises:
        OSError: the folder or its marker cannot be created.
    """
    import json
    import tempfile

    # Made under another name and renamed once marked, so that a folder named .ocr-<pid>-*
    # always holds its marker (a kill in between leaves a .ocr~<pid>- folder: a marked one is
    # removed like the others, an empty one is left: it is not provably ocr's).
    init = Path(tempfile.mkdtemp(dir=parent, prefix=f"{_INIT_PREFIX}{os.getpid()}-"))
    scratch = Path(parent, scratch_prefix() + init.name.split("-", 1)[1])
    try:
        fd = os.open(init / SCRATCH_MARKER,
                     os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        with os.fdopen(fd, "w", encoding="ascii") as f:
            json.dump({"ocr_scratch": 1, "pid": os.getpid()}, f)
        os.rename(init, scratch)  # mkdtemp's random part: no folder of that name exists
    except BaseException:
        shutil.rmtree(init, ignore_errors=True)
        raise
    return scratch


def _owner_in_name(name: str) -> str:
    prefix = _INIT_PREFIX if name.startswith(_INIT_PREFIX) else SCRATCH_PREFIX
    return name[len(prefix):].split("-", 1)[0]


def _marker_pid(entry: Path) -> int | None:
    """The PID in the marker of a staging folder, or None if it is not provably ocr's."""
    import json
    import stat

    try:
        if not stat.S_ISDIR(os.lstat(entry).st_mode):
            return None
        fd = os.open(entry / SCRATCH_MARKER, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK
                     | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        data = json.loads(os.read(fd, 256).decode("ascii"))
    except (OSError, ValueError):
        return None
    finally:
        os.close(fd)
    if not isinstance(data, dict) or data.get("ocr_scratch") != 1:
        return None
    pid = data.get("pid")
    if isinstance(pid, bool) or not isinstance(pid, int) or _owner_in_name(entry.name) != str(pid):
        return None
    return pid


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's, alive
        return True
    return True


def clean_stale_scratch(parent: str | os.PathLike) -> list[Path]:
    """Remove the leftover staging folders in ``parent``: hidden ``.ocr-<pid>-*`` (or, killed
    before the rename, ``.ocr~<pid>-*``) folders that hold ocr's marker (:data:`SCRATCH_MARKER`,
    naming the same PID) and whose owner is not running. Anything else is left alone (an empty
    ``.ocr~`` folder of a process killed before it wrote the marker included: not provably
    ocr's).

    A leftover holding ``old`` (results set aside by an interrupted ``--overwrite``, possibly
    the only copy) is kept, with one warning saying where they are.

    Returns:
        The folders removed.
    """
    removed: list[Path] = []
    try:
        entries = list(Path(parent).glob(f"{SCRATCH_PREFIX}*"))
        unnamed = list(Path(parent).glob(f"{_INIT_PREFIX}*"))
    except OSError:
        return removed
    for entry in entries + unnamed:
        owner = _marker_pid(entry)
        if owner is None or (owner != os.getpid() and _pid_alive(owner)):
            continue
        try:
            if (entry / "old").exists():
                warnings.warn(f"{entry} holds results set aside by an interrupted overwrite; "
                              f"move {entry / 'old'} back or delete it", stacklevel=2)
                continue
        except OSError:
            continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed
