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
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = ["POLL_INTERVAL", "saving", "terminate_like_interrupt", "watch_parent"]

POLL_INTERVAL = 0.5
"""Seconds between two checks of the parent PID."""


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
    if threading.current_thread() is not threading.main_thread():
        yield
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
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if received:
        raise KeyboardInterrupt(signal.Signals(received[0]).name)
