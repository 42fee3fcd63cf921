"""Where a study's runs execute: in this process, in local worker processes, or on a Dask
cluster.

Every executor maps a picklable, module-level function over items and yields the results as
they finish (in any order). A run is a pure function of its item, so every executor gives the
same results.
"""

from __future__ import annotations

import abc
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from ocr.exceptions import ExecutorError
from ocr.safe_paths import short_repr
from ocr.studies.pool_map import new_pool, resilient_map, terminate

__all__ = ["DaskExecutor", "Executor", "ExecutorError", "InProcessExecutor", "ProcessExecutor",
           "check_address", "make_executor"]

DASK_HINT = 'pip install "ocr-control[dask]"'
DEFAULT_NO_WORKER_TIMEOUT = 60.0
"""Seconds a Dask study waits while the cluster has no worker, then fails (rows kept)."""
NO_WORKER_ENV = "OCR_DASK_NO_WORKER_TIMEOUT"


class Executor(abc.ABC):
    """Runs ``fn(item)`` for each item; use as a context manager (closes the workers)."""

    description: str = ""
    """One line for the terminal, e.g. ``"2 local processes"``."""

    @abc.abstractmethod
    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any],
                      on_crash: Callable[[Any, str], Any] | None = None) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes.

        An exception raised by ``fn`` is re-raised here; the runs not yet started are cancelled
        when the iterator is closed or raises. ``on_crash(item, message)`` gives the result of
        an item whose worker process died running it (local processes: twice in a row).
        """

    def close(self) -> None:  # noqa: B027 - nothing to release by default
        """Release the workers (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class InProcessExecutor(Executor):
    """One run after the other in this process (the default; Ctrl-C stops the current run)."""

    description = "in-process"

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any],
                      on_crash: Callable[[Any, str], Any] | None = None) -> Iterator[Any]:
        for item in items:
            yield fn(item)


def _drain(cancel: Callable[[], None], results: Iterable,
           failed: Callable[[Any, BaseException], Any] | None = None) -> Iterator:
    """The results of finished futures; ``cancel`` the rest when done or on an error.
    ``failed(future, exception)`` gives the result of a failed future (or raises)."""
    try:
        for fut in results:
            try:
                result = fut.result()
            except Exception as exc:
                if failed is None:
                    raise
                result = failed(fut, exc)
            yield result
    finally:
        cancel()


class ProcessExecutor(Executor):
    """``workers`` local processes (``concurrent.futures.ProcessPoolExecutor``, spawned).

    The workers exit soon after this process dies, and a worker that dies (out-of-memory
    killer, a crash) does not stop the others: see :mod:`ocr.studies.pool_map`.

    Args:
        workers: Number of processes, >= 1.

    Raises:
        ExecutorError: workers < 1.
    """

    def __init__(self, workers: int) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ExecutorError(f"--workers must be an integer >= 1, got {workers!r}")
        self.workers = workers
        self.description = f"{workers} local process{'es' if workers > 1 else ''}"
        self._pool: ProcessPoolExecutor | None = None

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any],
                      on_crash: Callable[[Any, str], Any] | None = None) -> Iterator[Any]:
        return resilient_map(self, fn, list(items), on_crash)

    def pool(self) -> ProcessPoolExecutor:
        """The current pool (made on first use; its workers watch this process)."""
        if self._pool is None:
            self._pool = new_pool(self.workers)
        return self._pool

    def discard_pool(self) -> None:
        """Drop a broken pool (a worker died); the next :meth:`pool` makes a new one."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def terminate_workers(self) -> None:
        """Stop the running runs now (their results would be dropped), not at their end."""
        terminate(self._pool)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _no_worker_timeout() -> float:
    text = os.environ.get(NO_WORKER_ENV, "").strip()
    try:
        value = float(text) if text else DEFAULT_NO_WORKER_TIMEOUT
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ExecutorError(f"{NO_WORKER_ENV}={text!r} is not a positive number of seconds; "
                            f"unset it (default {DEFAULT_NO_WORKER_TIMEOUT:g}) or give e.g. 300")
    return value


class DaskExecutor(Executor):
    """The workers of a Dask distributed scheduler (``pip install "ocr-control[dask]"``).

    The workers need ``ocr`` installed (same version) and, for runs on URDF files, the files at
    the same absolute paths.

    Args:
        address: Scheduler address, e.g. ``"tcp://127.0.0.1:8786"``.
        timeout: Seconds to wait for the connection.

    Once no worker has been connected for ``$OCR_DASK_NO_WORKER_TIMEOUT`` seconds (default 60)
    while runs are left, the results iterator raises ExecutorError (the rows so far are kept).

    Raises:
        ExecutorError: dask/distributed is not installed, or the scheduler cannot be reached.
    """

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        check_address(address)  # a malformed one fails at once (Dask would hang on it for 20 s)
        try:
            from distributed import Client
        except ImportError:
            raise ExecutorError(f"--scheduler needs Dask distributed; install it with "
                                f"{DASK_HINT}") from None
        self.no_worker_timeout = _no_worker_timeout()
        self._client: Any
        try:
            self._client = Client(address, timeout=f"{timeout}s", set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler at {address!r} ({exc}); start "
                                "one with `dask scheduler` and check the address") from None
        self.address = address
        workers = len(self._client.scheduler_info().get("workers", {}))
        self.description = f"Dask scheduler {address} ({workers} workers)"

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any],
                      on_crash: Callable[[Any, str], Any] | None = None) -> Iterator[Any]:
        from distributed import KilledWorker

        items = list(items)
        futures = [self._client.submit(fn, item, pure=False) for item in items]
        client = self._client
        item_of = {f.key: item for f, item in zip(futures, items, strict=True)}

        def crashed(fut, exc: BaseException):
            if on_crash is None or not isinstance(exc, KilledWorker):
                raise exc
            return on_crash(item_of[fut.key], f"the Dask workers running it died ({exc})")

        return _drain(lambda: client.cancel(futures), self._as_completed(futures), crashed)

    def _as_completed(self, futures: list) -> Iterator:
        """Futures as they finish; ExecutorError once the cluster has had no worker for
        ``no_worker_timeout`` seconds (the runs would wait forever)."""
        from distributed import as_completed as dask_completed

        pending = dask_completed(futures, loop=self._client.loop)
        alone_since, last_check = None, time.monotonic()
        while not pending.is_empty():
            if pending.has_ready():
                yield from pending.next_batch(block=False)
                alone_since = None
                continue
            time.sleep(0.05)
            if time.monotonic() - last_check < 1.0:
                continue
            last_check = time.monotonic()
            if self._client.scheduler_info().get("workers"):
                alone_since = None
            elif alone_since is None:
                alone_since = time.monotonic()
            elif time.monotonic() - alone_since > self.no_worker_timeout:
                raise ExecutorError(
                    f"the Dask scheduler {self.address} has had no worker for "
                    f"{self.no_worker_timeout:g} s ({pending.count()} run(s) left; the rows so far "
                    f"are kept); start `dask worker {self.address}` and run the study again to "
                    f"resume (or raise {NO_WORKER_ENV})")

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None


_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
                      r":[0-9]{1,5}")


def check_address(address: str) -> str:
    """A Dask scheduler address of the form ``[tcp://]HOST:PORT``, checked before connecting.

    Raises:
        ExecutorError: it is not of that form.
    """
    match = _ADDRESS.fullmatch(address)
    if match is None or not 0 < int(address.rsplit(":", 1)[1]) < 65536:
        raise ExecutorError(f"--scheduler {short_repr(address)} is not a scheduler address; give "
                            "[tcp://]HOST:PORT, e.g. tcp://127.0.0.1:8786")
    return address


def make_executor(workers: int = 1, scheduler: str | None = None) -> Executor:
    """The executor for ``--workers N`` and ``--scheduler ADDRESS``.

    Args:
        workers: Local processes; 1 runs in this process.
        scheduler: Dask scheduler address; when given, ``workers`` is ignored.

    Raises:
        ExecutorError: see :class:`ProcessExecutor` and :class:`DaskExecutor`.
    """
    if scheduler:
        return DaskExecutor(scheduler)
    if workers == 1:
        return InProcessExecutor()
    return ProcessExecutor(workers)
