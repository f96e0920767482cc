""":class:`BufferedHistorianWriter`: the writer side of a monitor. A historian that is down,
full or slow never stops the writer: records wait in a bounded queue that a thread writes in
batches, retrying; when the queue is full the oldest records are dropped, logged and counted.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from schemas.records import IndicatorRecord

from .errors import HistorianConfigError
from .model import Historian

logger = logging.getLogger(__name__)

#: Default most records waiting (about 1 h of a 40-bearing machine at 10 s windows).
DEFAULT_MAX_RECORDS = 100_000
#: Default records per write.
DEFAULT_BATCH = 1000
#: Least time between two warnings about lost records (s).
LOSS_LOG_S = 10.0


@dataclass(frozen=True)
class WriterStatus:
    """What a writer reports for status.

    Attributes
    ----------
    ok : bool
        False since the last write failed, until one succeeds.
    error : str or None
        The last error while ``ok`` is False.
    queued : int
        Records waiting (the batch being written included).
    written : int
        Records handed to the historian successfully (already stored ones included).
    lost : int
        Records dropped because the queue was full (or still queued at close).
    failures : int
        Failed write attempts.
    """

    ok: bool
    error: str | None
    queued: int
    written: int
    lost: int
    failures: int


class BufferedHistorianWriter:
    """Write records to a historian from a thread, through a queue of at most ``max_records``.

    Parameters
    ----------
    connect : callable
        ``connect() -> Historian``, called in the thread, again after it failed (e.g.
        ``lambda: open_historian(url)``); so a historian down at start is no error either.
    max_records : int
        Most records waiting; beyond it the oldest are dropped and counted in ``lost``.
    batch : int
        Most records per :meth:`Historian.write`.
    retry_s : float
        Wait after a failed write before the next attempt (s).
    maintain : callable, optional
        ``maintain(historian)``, run in the thread after the first successful write and then
        at most every ``maintain_every_s`` (e.g. pruning by ``records_max_age_d``); its
        errors are logged, never counted as write failures.
    maintain_every_s : float
        Least time between two ``maintain`` calls (s).

    Notes
    -----
    A failed batch is written again in full: the historian skips what it already stored, so
    a retry after a write whose commit was lost with the connection never counts twice.
    """

    def __init__(
        self,
        connect: Callable[[], Historian],
        max_records: int = DEFAULT_MAX_RECORDS,
        batch: int = DEFAULT_BATCH,
        retry_s: float = 1.0,
        maintain: Callable[[Historian], object] | None = None,
        maintain_every_s: float = 3600.0,
    ) -> None:
        if max_records < 1:
            raise HistorianConfigError("max_records", "must be >= 1", max_records)
        if batch < 1:
            raise HistorianConfigError("batch", "must be >= 1", batch)
        if not retry_s >= 0:
            raise HistorianConfigError("retry_s", "must be >= 0 (s)", retry_s)
        self._connect = connect
        self.max_records = int(max_records)
        self.batch = int(batch)
        self.retry_s = float(retry_s)
        self._queue: collections.deque[IndicatorRecord] = collections.deque()
        self._cond = threading.Condition()
        self._inflight = 0
        self._closing = False
        self._abort = False
        self._ok = True
        self._error: str | None = None
        self._written = 0
        self._lost = 0
        self._failures = 0
        self._last_loss_log = -LOSS_LOG_S
        self._unlogged_loss = 0
        self._historian: Historian | None = None
        if not maintain_every_s > 0:
            raise HistorianConfigError("maintain_every_s", "must be > 0 (s)", maintain_every_s)
        self._maintain = maintain
        self.maintain_every_s = float(maintain_every_s)
        self._next_maintain = -1.0  # monotonic time of the next maintain call
        self._thread = threading.Thread(target=self._run, name="historian-writer", daemon=True)
        self._thread.start()

    # ---- the writer's side ------------------------------------------------------------------
    def write(self, records: Iterable[IndicatorRecord]) -> int:
        """Queue records; never blocks on the database and never raises for it.

        Returns
        -------
        int
            Records queued (all of them; older ones may have been dropped to make room).
        """
        new = list(records)
        if not new:
            return 0
        with self._cond:
            if self._closing:
                self._lose(new, "the writer is closed")
                return 0
            self._queue.extend(new)
            extra = len(self._queue) - self.max_records
            if extra > 0:
                self._lose([self._queue.popleft() for _ in range(extra)], "the queue is full")
            self._cond.notify_all()
        return len(new)

    def _lose(self, recs: list[IndicatorRecord], why: str) -> None:
        # lock held
        self._lost += len(recs)
        self._unlogged_loss += len(recs)
        now = time.monotonic()
        if now - self._last_loss_log >= LOSS_LOG_S:
            t = [r.window_start_ns for r in recs]
            logger.warning(
                "historian: %d record(s) lost (%s; %d in all; these windows %d..%d ns): "
                "`clearmon historian import` rebuilds them from the logs",
                self._unlogged_loss,
                why,
                self._lost,
                min(t),
                max(t),
            )
            self._last_loss_log = now
            self._unlogged_loss = 0

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait until every queued record is written; False if ``timeout_s`` passed first."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._cond:
            while self._queue or self._inflight:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cond.wait(left if left is not None else 0.5)
        return True

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued (for at most ``timeout_s``), stop the thread, close the
        historian; records still queued then are lost (logged and counted)."""
        drained = self.flush(timeout_s)
        with self._cond:
            self._closing = True
            if not drained:
                self._abort = True
            self._cond.notify_all()
        self._thread.join(timeout=max(timeout_s, 1.0) + self.retry_s)
        with self._cond:
            if self._queue:
                self._last_loss_log = -LOSS_LOG_S
                self._lose(list(self._queue), "still queued at close")
                self._queue.clear()
        h = self._historian
        if h is not None:
            try:
                h.close()
            except Exception as exc:  # closing a broken connection
                logger.debug("historian close: %s", exc)

    def __enter__(self) -> BufferedHistorianWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- status -----------------------------------------------------------------------------
    @property
    def lost(self) -> int:
        """Records lost so far."""
        with self._cond:
            return self._lost

    def status(self) -> WriterStatus:
        """The writer's counters and state now."""
        with self._cond:
            return WriterStatus(
                ok=self._ok,
                error=self._error,
                queued=len(self._queue) + self._inflight,
                written=self._written,
                lost=self._lost,
                failures=self._failures,
            )

    # ---- the thread -------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if self._abort or (self._closing and not self._queue):
                    return
                n = min(self.batch, len(self._queue))
                batch = [self._queue.popleft() for _ in range(n)]
                self._inflight = n
            try:
                if self._historian is None:
                    self._historian = self._connect()
                self._historian.write(batch)
            except Exception as exc:
                self._failed(batch, exc)
                with self._cond:
                    self._inflight = 0
                    self._cond.notify_all()
                    if not self._abort:
                        self._cond.wait(self.retry_s)  # close() wakes it
                continue
            with self._cond:
                self._written += n
                self._inflight = 0
                if not self._ok:
                    logger.info("historian: writing again (%d record(s) queued)", len(self._queue))
                self._ok, self._error = True, None
                self._cond.notify_all()
            if self._maintain is not None and time.monotonic() >= self._next_maintain:
                self._next_maintain = time.monotonic() + self.maintain_every_s
                try:
                    self._maintain(self._historian)
                except Exception as exc:  # maintenance never stops the writing
                    logger.warning("historian: maintenance failed: %s: %s", type(exc).__name__, exc)

    def _failed(self, batch: list[IndicatorRecord], exc: Exception) -> None:
        with self._cond:
            self._failures += 1
            if self._ok:
                logger.warning(
                    "historian: write failed, retrying every %.1f s: %s", self.retry_s, exc
                )
            self._ok, self._error = False, f"{type(exc).__name__}: {exc}"
            self._queue.extendleft(reversed(batch))  # oldest first again
            extra = len(self._queue) - self.max_records
            if extra > 0:
                self._lose([self._queue.popleft() for _ in range(extra)], "the queue is full")
