"""Where a study's runs execute: in this process, in local worker processes, or on a Dask
cluster.

Every executor maps a picklable, module-level function over items and yields the results as
they finish (in any order). A run is a pure function of its item, so every executor gives the
same results.
"""

from __future__ import annotations

import abc
import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from ocr.exceptions import ExecutorError

__all__ = ["DaskExecutor", "Executor", "ExecutorError", "InProcessExecutor", "ProcessExecutor",
           "make_executor"]

DASK_HINT = 'pip install "ocr-control[dask]"'


class Executor(abc.ABC):
    """Runs ``fn(item)`` for each item; use as a context manager (closes the workers)."""

    description: str = ""
    """One line for the terminal, e.g. ``"2 local processes"``."""

    @abc.abstractmethod
    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes.

        An exception raised by ``fn`` is re-raised here; the runs not yet started are cancelled
        when the iterator is closed or raises.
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

    def map_unordered(self, fn, items):
        for item in items:
            yield fn(item)


def _drain(cancel: Callable[[], None], results: Iterable) -> Iterator:
    """The results of finished futures; ``cancel`` the rest when done or on an error."""
    try:
        for fut in results:
            yield fut.result()
    finally:
        cancel()


class ProcessExecutor(Executor):
    """``workers`` local processes (``concurrent.futures.ProcessPoolExecutor``, spawned).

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

    def map_unordered(self, fn, items):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context("spawn"))
        futures = [self._pool.submit(fn, item) for item in items]

        def cancel() -> None:
            for fut in futures:
                fut.cancel()

        return _drain(cancel, as_completed(futures))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor(Executor):
    """The workers of a Dask distributed scheduler (``pip install "ocr-control[dask]"``).

    The workers need ``ocr`` installed (same version) and, for runs on URDF files, the files at
    the same absolute paths.

    Args:
        address: Scheduler address, e.g. ``"tcp://127.0.0.1:8786"``.
        timeout: Seconds to wait for the connection.

    Raises:
        ExecutorError: dask/distributed is not installed, or the scheduler cannot be reached.
    """

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ExecutorError(f"--scheduler needs Dask distributed; install it with "
                                f"{DASK_HINT}") from None
        try:
            self._client = Client(address, timeout=f"{timeout}s", set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler at {address!r} ({exc}); start "
                                "one with `dask scheduler` and check the address") from None
        self.address = address
        workers = len(self._client.scheduler_info().get("workers", {}))
        self.description = f"Dask scheduler {address} ({workers} workers)"

    def map_unordered(self, fn, items):
        from distributed import as_completed as dask_completed

        futures = [self._client.submit(fn, item, pure=False) for item in items]
        client = self._client
        return _drain(lambda: client.cancel(futures), dask_completed(futures, loop=client.loop))

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None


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
