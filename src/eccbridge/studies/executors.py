"""Where a study's runs execute: this process, local worker processes, or a Dask cluster.

Every executor has the same promise, whatever runs the work: :meth:`Executor.run` yields one
:class:`Outcome` per item **as it finishes** (so a caller can show progress and write partial
results), a run that raises is **reported and retried once** (``on_retry``), and a run that fails
twice comes back as an outcome with its error, never dropped. An executor that breaks down (a
lost Dask scheduler, a crashed pool that cannot be rebuilt) raises :class:`ExecutorError` after
the outcomes so far have been yielded: the caller keeps them.

* :class:`LocalExecutor`: ``workers`` processes of this machine (``concurrent.futures``), or this
  process alone with one worker; a worker process that dies takes its runs with it, so they are
  resubmitted to a fresh pool (counted as an attempt).
* :class:`DaskExecutor`: a Dask cluster, ``tcp://HOST:8786`` (started with ``dask scheduler`` and
  ``dask worker``) or ``local:N`` (a cluster of N worker processes on 127.0.0.1 started here).
  Items travel in batches of about an eighth of a worker's share (Dask costs a few milliseconds
  per task; a sweep's run is tens of milliseconds); a batch reports each item's value or error,
  so one failed run is retried alone. Dask's ``distributed`` is the optional ``dask`` extra,
  imported only here.

The function and items are pickled to the workers: a plain module-level function of a small
frozen dataclass (a sweep case, a gait trial) each.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Generic, TypeVar

from eccbridge.errors import EccbridgeError, UsageError

T = TypeVar("T")
R = TypeVar("R")

DASK_EXTRA_MESSAGE = (
    "--scheduler needs Dask's distributed, the 'dask' extra: pip install 'eccbridge[dask]'"
)
MAX_ATTEMPTS = 2
"""A run is tried at most this often (one retry)."""


class ExecutorError(EccbridgeError):
    """The executor itself broke down (a lost scheduler); the outcomes so far were yielded."""

    exit_code = 1


@dataclass(frozen=True, slots=True)
class Outcome(Generic[T, R]):
    """One item's end: its value, or the error of its last attempt."""

    index: int
    item: T
    value: R | None
    error: str | None
    attempts: int

    @property
    def ok(self) -> bool:
        """Whether the run returned a value."""
        return self.error is None


RetryHook = Callable[[int, str], None]
"""``on_retry(index, error)``: a run failed once and is being retried."""


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


class Executor(ABC):
    """Runs a function over items (module notes); a context manager that frees its workers."""

    workers: int
    description: str

    @abstractmethod
    def run(
        self, fn: Callable[[T], R], items: Sequence[T], on_retry: RetryHook | None = None
    ) -> Iterator[Outcome[T, R]]:
        """Yield each item's :class:`Outcome` as it finishes (module notes)."""

    def close(self) -> None:  # noqa: B027 - nothing to free by default
        """Free the workers."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class LocalExecutor(Executor):
    """This machine: ``workers`` processes, or this process alone for one worker."""

    def __init__(self, workers: int | None = None) -> None:
        n = default_workers() if workers is None else workers
        if n < 1:
            raise UsageError(f"workers must be >= 1, got {n}")
        self.workers = n
        self.description = "this process" if n == 1 else f"{n} local processes"
        self._pool: cf.ProcessPoolExecutor | None = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def run(
        self, fn: Callable[[T], R], items: Sequence[T], on_retry: RetryHook | None = None
    ) -> Iterator[Outcome[T, R]]:
        if self.workers == 1 or len(items) <= 1:
            yield from self._in_process(fn, items, on_retry)
        else:
            yield from self._in_pool(fn, items, on_retry)

    def _in_process(
        self, fn: Callable[[T], R], items: Sequence[T], on_retry: RetryHook | None
    ) -> Iterator[Outcome[T, R]]:
        for i, item in enumerate(items):
            for attempt in range(1, MAX_ATTEMPTS + 1):
                try:
                    value = fn(item)
                except Exception as exc:  # a run's failure is its outcome, never the study's
                    error = _describe(exc)
                    if attempt < MAX_ATTEMPTS:
                        if on_retry is not None:
                            on_retry(i, error)
                        continue
                    yield Outcome(i, item, None, error, attempt)
                else:
                    yield Outcome(i, item, value, None, attempt)
                break

    def _in_pool(
        self, fn: Callable[[T], R], items: Sequence[T], on_retry: RetryHook | None
    ) -> Iterator[Outcome[T, R]]:
        attempts = [0] * len(items)
        queue = list(range(len(items)))
        while queue:
            broken: list[int] = []
            yield from self._pool_round(fn, items, queue, attempts, broken, on_retry)
            queue = []
            for i in broken:
                error = "the worker process died"
                if attempts[i] >= MAX_ATTEMPTS:
                    yield Outcome(i, items[i], None, error, attempts[i])
                    continue
                if on_retry is not None:
                    on_retry(i, error)
                queue.append(i)

    def _pool_round(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        queue: list[int],
        attempts: list[int],
        broken: list[int],
        on_retry: RetryHook | None,
    ) -> Iterator[Outcome[T, R]]:
        """The runs in ``queue`` (and their retries) on the executor's pool, kept from one call
        to the next (a search's batches); the runs a dead worker took with it go to ``broken``,
        and the pool, broken with them, is replaced at the next round."""
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers)
        pool = self._pool
        pending: dict[cf.Future[R], int] = {}

        def submit(i: int) -> None:
            attempts[i] += 1
            try:
                pending[pool.submit(fn, items[i])] = i
            except cf.process.BrokenProcessPool:
                broken.append(i)

        try:
            for i in queue:
                submit(i)
            while pending:
                finished, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    i = pending.pop(fut)
                    exc = fut.exception()
                    if exc is None:
                        yield Outcome(i, items[i], fut.result(), None, attempts[i])
                    elif isinstance(exc, cf.process.BrokenProcessPool):
                        broken.append(i)  # a worker died: the runs in the pool are lost
                    elif attempts[i] < MAX_ATTEMPTS:
                        if on_retry is not None:
                            on_retry(i, _describe(exc))
                        submit(i)
                    else:
                        yield Outcome(i, items[i], None, _describe(exc), attempts[i])
        finally:
            if broken or pending:  # a dead worker, or the caller stopped early: start afresh
                for fut in pending:
                    fut.cancel()
                self.close()


def batch_size(n_items: int, workers: int) -> int:
    """Items per Dask task: about eight tasks per worker, so that Dask's few milliseconds per
    task stay small against the runs while results still stream in steadily."""
    return max(1, math.ceil(n_items / (8 * max(1, workers))))


def run_batch(fn: Callable[[T], R], items: Sequence[T]) -> list[tuple[bool, Any]]:
    """Run ``fn`` on each item in a worker: ``(True, value)`` or ``(False, error text)``."""
    out: list[tuple[bool, Any]] = []
    for item in items:
        try:
            out.append((True, fn(item)))
        except Exception as exc:  # one item's failure must not lose its batch's others
            out.append((False, _describe(exc)))
    return out


def _distributed() -> Any:
    """Dask's ``distributed`` module, or one clear line naming the extra."""
    try:
        import distributed
    except ImportError:
        raise UsageError(DASK_EXTRA_MESSAGE) from None
    return distributed


class _QuietLogs:
    """Dask's own loggers (and asyncio's) held at CRITICAL while an executor lives: Dask logs
    every failed task and every reconnection attempt with a traceback."""

    def __init__(self) -> None:
        names = ["asyncio", "distributed"] + [
            n for n in logging.root.manager.loggerDict if n.startswith("distributed.")
        ]
        self.levels = {n: logging.getLogger(n).level for n in names}
        for n in names:
            logging.getLogger(n).setLevel(logging.CRITICAL)

    def restore(self) -> None:
        for n, level in self.levels.items():
            logging.getLogger(n).setLevel(level)


class DaskExecutor(Executor):
    """A Dask cluster: ``tcp://HOST:PORT`` or ``local:N`` (module notes)."""

    def __init__(self, scheduler: str, *, connect_timeout_s: float = 10.0) -> None:
        n_local = 0
        if scheduler.startswith("local:"):
            text = scheduler.split(":", 1)[1]
            n_local = int(text) if text.isdigit() else 0
            if n_local < 1:
                raise UsageError(f"--scheduler local:N needs N >= 1 workers, got {scheduler!r}")
        elif not scheduler.startswith(("tcp://", "tls://")):
            raise UsageError(f"--scheduler: expected tcp://HOST:PORT or local:N, got {scheduler!r}")
        dd = _distributed()
        self._quiet = _QuietLogs()  # the study reports failures itself, each in one line
        self.cluster: Any = None
        self.address = scheduler
        if n_local:
            self.cluster = dd.LocalCluster(
                n_workers=n_local, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.CRITICAL,
            )  # fmt: skip
            self.address = self.cluster.scheduler_address
        try:
            self.client: Any = dd.Client(self.address, timeout=connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ExecutorError(
                f"cannot reach the Dask scheduler at {self.address}: {_describe(exc)}"
            ) from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.description = f"Dask at {self.address} ({self.workers} workers)"

    def run(
        self, fn: Callable[[T], R], items: Sequence[T], on_retry: RetryHook | None = None
    ) -> Iterator[Outcome[T, R]]:
        """As :meth:`Executor.run`; the items travel in batches (:func:`batch_size`), each
        task returns its items' values or errors, and a failed item is retried alone."""
        dd = _distributed()
        attempts = [1] * len(items)
        done = 0
        size = batch_size(len(items), self.workers)
        chunks = {}
        try:
            pending = dd.as_completed()
            for first in range(0, len(items), size):
                idx = list(range(first, min(first + size, len(items))))
                fut = self.client.submit(run_batch, fn, [items[i] for i in idx], pure=False)
                chunks[fut.key] = idx
                pending.add(fut)
            for fut in pending:
                idx = chunks.pop(fut.key)
                if fut.status == "cancelled":
                    raise ExecutorError(self._lost(done, len(items), "its runs were cancelled"))
                if fut.status == "error":  # the task itself failed (a worker died with it)
                    whole = _describe(fut.exception())
                    answers: list[tuple[bool, Any]] = [(False, whole)] * len(idx)
                else:
                    answers = fut.result()
                for i, (ok, value) in zip(idx, answers, strict=True):
                    if ok:
                        done += 1
                        yield Outcome(i, items[i], value, None, attempts[i])
                    elif attempts[i] < MAX_ATTEMPTS:
                        if on_retry is not None:
                            on_retry(i, value)
                        attempts[i] += 1
                        retry = self.client.submit(run_batch, fn, [items[i]], pure=False)
                        chunks[retry.key] = [i]
                        pending.add(retry)
                    else:
                        done += 1
                        yield Outcome(i, items[i], None, value, attempts[i])
        except ExecutorError:
            raise
        except (OSError, TimeoutError, dd.CancelledError) as exc:
            raise ExecutorError(self._lost(done, len(items), _describe(exc))) from None

    def _lost(self, done: int, total: int, why: str) -> str:
        return (
            f"lost the Dask scheduler at {self.address} after {done} of {total} runs ({why}); "
            "the results so far are kept"
        )

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            try:
                client.close(timeout=5)
            except Exception:  # closing a client whose scheduler is gone must not hide why
                logging.getLogger(__name__).debug("closing the Dask client", exc_info=True)
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
        self._quiet.restore()


def make_executor(scheduler: str | None, workers: int | None) -> Executor:
    """``--scheduler`` and ``--workers`` of the study commands: local processes by default."""
    if scheduler is None:
        return LocalExecutor(workers)
    if workers is not None:
        raise UsageError("--workers is for local processes; a Dask cluster brings its own")
    return DaskExecutor(scheduler)
