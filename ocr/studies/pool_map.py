"""Mapping over a local process pool that survives a worker's death.

A worker can die without an exception: the out-of-memory killer, a segfault in a C++ library, a
stray ``kill -9``. ``concurrent.futures`` then breaks the whole pool, every run in flight fails
with ``BrokenProcessPool`` and the study would stop, again on every resume. Here each call
leaves a token file while it runs, so that after a break the runs that were in flight are
known: the finished results are kept, each run in flight is retried alone in a fresh one-process
pool (a run that kills its worker again is reported through ``on_crash``), and the others go
on in a new pool.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from ocr.exceptions import ExecutorError
from ocr.lifecycle import watch_parent

__all__ = ["new_pool", "resilient_map", "terminate", "tracked_call"]


def new_pool(workers: int) -> ProcessPoolExecutor:
    """A spawned pool whose workers exit soon after this process dies (even by SIGKILL)."""
    # The parent's PID is passed, not read in the worker: a worker still importing when the
    # parent is killed would read its new parent (init) and never exit.
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=watch_parent, initargs=(os.getpid(),))


def tracked_call(fn: Callable[[Any], Any], key: str, item: Any, token_dir: str) -> Any:
    """``fn(item)`` in a worker, with ``token_dir/key`` present while it runs."""
    token = Path(token_dir, key)
    token.write_text(str(os.getpid()), encoding="ascii")
    result = fn(item)
    token.unlink(missing_ok=True)
    return result


def _processes(pool: ProcessPoolExecutor | None) -> list:
    return list((getattr(pool, "_processes", None) or {}).values())


def terminate(pool: ProcessPoolExecutor | None) -> None:
    """Stop a pool's worker processes now (their runs' results would be dropped)."""
    for proc in _processes(pool):
        if proc.is_alive():
            proc.terminate()


def _alone(fn, key: str, item, token_dir: str, on_crash) -> Any:
    """Run one item in a fresh one-process pool; a second death goes to on_crash."""
    pool = new_pool(1)
    finished = False
    try:
        future = pool.submit(tracked_call, fn, key, item, token_dir)
        procs = _processes(pool)
        try:
            result = future.result()
        except BrokenProcessPool:
            codes = [p.exitcode for p in procs if p.exitcode is not None]
            message = (f"the worker process died while running it twice (exit code "
                       f"{codes[0] if codes else '?'}: killed, e.g. by the out-of-memory "
                       "killer, or crashed)")
            if on_crash is None:
                raise ExecutorError(message) from None
            result = on_crash(item, message)
        finished = True
        return result
    finally:
        if not finished:
            terminate(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        Path(token_dir, key).unlink(missing_ok=True)


def resilient_map(owner: Any, fn: Callable[[Any], Any], items: list[Any],
                  on_crash: Callable[[Any, str], Any] | None = None) -> Iterator[Any]:
    """Yield ``fn(item)`` for every item as each finishes, surviving dead workers.

    Args:
        owner: The :class:`~ocr.studies.executors.ProcessExecutor` (its ``pool()`` gives the
            current pool, ``discard_pool()`` drops a broken one).
        fn: A picklable, module-level function.
        items: Picklable items.
        on_crash: ``on_crash(item, message)`` gives the result of an item whose worker died
            twice running it; without it such an item raises ExecutorError.
    """
    pending = dict(enumerate(items))
    token_dir = tempfile.mkdtemp(prefix="ocr-running-")
    futures: dict = {}
    finished, fruitless = False, 0
    try:
        while pending:
            pool = owner.pool()
            futures = {pool.submit(tracked_call, fn, str(k), item, token_dir): k
                       for k, item in pending.items()}
            broken = False
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    broken = True
                    break
                del pending[futures[fut]]
                yield result
            if not broken:
                break
            owner.discard_pool()
            for fut, k in futures.items():  # finished before the break, not yet yielded
                if k in pending and fut.done() and not fut.cancelled() and not fut.exception():
                    del pending[k]
                    yield fut.result()
            futures = {}
            suspects = sorted(int(p.name) for p in Path(token_dir).iterdir()
                              if p.name.isdigit() and int(p.name) in pending)
            for token in Path(token_dir).iterdir():
                token.unlink(missing_ok=True)
            fruitless = 0 if suspects else fruitless + 1
            if fruitless > 2:
                raise ExecutorError("the worker processes keep dying before they run anything; "
                                    "check the memory limits, or run with --workers 1")
            for k in suspects:
                result = _alone(fn, str(k), pending[k], token_dir, on_crash)
                del pending[k]
                yield result
        finished = True
    finally:
        for fut in futures:
            fut.cancel()
        if not finished:
            owner.terminate_workers()
        shutil.rmtree(token_dir, ignore_errors=True)
