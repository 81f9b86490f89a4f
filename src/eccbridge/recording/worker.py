"""Off the control path: a listener that hands samples to a worker thread, handled in batches.

The rig calls listeners on its reader thread, which also feeds the device's watchdog; a slow
listener delays reading. A :class:`BatchWorker` listener therefore only appends the sample and
the wall-clock time of its arrival to a bounded deque (an atomic operation under the GIL, no
lock). A worker thread drains it every ``interval_s`` and hands each batch to :meth:`handle`. If
the worker falls behind, the deque's bound (``max_pending``) drops samples, counted in
:attr:`dropped`, rather than growing without limit or blocking the reader.

A failure of the handler is kept in :attr:`error` (the batches after it are not handled) and
never raised into the rig: the recording fails, never the run. :meth:`close` hands over what is
left, joins the worker with a bound (it is a daemon thread, so a wedged sink can never keep the
process alive) and calls :meth:`finish` once, to write the file's end; it is idempotent and the
caller reports :attr:`error` as a warning after the command's own outcome.
"""

from __future__ import annotations

import collections
import threading
import time
from typing import Self

from eccbridge.errors import UsageError
from eccbridge.rig.samples import Sample


class BatchWorker:
    """Base of the recording listeners (subclasses define :meth:`handle` and :meth:`finish`)."""

    def __init__(
        self,
        *,
        name: str,
        interval_s: float = 0.1,
        max_pending: int = 200_000,
        close_timeout_s: float = 10.0,
    ) -> None:
        if not 0.0 < interval_s <= 10.0:
            raise UsageError(f"interval_s must be in (0, 10] s, got {interval_s}")
        self.interval_s = interval_s
        self.max_pending = max_pending
        self.close_timeout_s = close_timeout_s
        self.dropped = 0
        self.batches = 0
        self.error: BaseException | None = None
        self._pending: collections.deque[tuple[float, Sample]] = collections.deque()
        self._stop = threading.Event()
        self._closed = False
        self._close_lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def __call__(self, sample: Sample) -> None:
        """On the reader thread: hand the sample over, nothing else (drop it if far behind)."""
        if len(self._pending) >= self.max_pending or self._closed:
            self.dropped += 1
            return
        self._pending.append((time.time(), sample))

    def handle(self, samples: list[Sample], wall_s: list[float]) -> None:
        """Record a batch (on the worker thread); ``wall_s``: each sample's arrival, Unix s."""
        raise NotImplementedError

    def finish(self) -> None:
        """Write the end of the recording (once, from :meth:`close`)."""
        raise NotImplementedError

    def _drain(self) -> None:
        n = len(self._pending)
        if n == 0 or self.error is not None:
            return
        batch = [self._pending.popleft() for _ in range(n)]
        try:
            self.handle([s for _, s in batch], [w for w, _ in batch])
            self.batches += 1
        except Exception as exc:  # the recording fails, never the run
            self.error = exc

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            self._drain()

    def close(self) -> None:
        """Handle what is left, then :meth:`finish`; idempotent, bounded in time, never raises."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._thread.join(self.close_timeout_s)
        if self._thread.is_alive():
            self.error = self.error or TimeoutError("the recording worker did not stop")
        else:
            self._drain()
        try:
            self.finish()
        except Exception as exc:
            self.error = self.error or exc

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
