"""A short-lived cache of a bearing's answers, void as soon as a new record of it arrives.

Dashboards poll: ten browsers refreshing a bearing's trend every few seconds would each make
the API query the monitors and rebuild the same JSON. The cache keeps the finished answer
(status 200 only) per request URL, with the bearing's *record version* at the time it was
built: the number of that bearing's indicator records the API's subscription has seen. An
answer is served again only while that version is unchanged and for at most ``ttl_s``, so

- a new window of the bearing makes the next request ask the monitors again (no waiting for
  the time-to-live), and
- what the subscription cannot see (a monitor restarted with another history, a record lost on
  the way) is picked up after ``ttl_s`` at the latest.

The monitors stay the only source of truth; the cache holds nothing that cannot be thrown away.
Errors (4xx, 5xx) are never cached, and the token check runs before any cached answer is sent.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import Response

#: Header telling whether an answer came from the cache (``hit``) or was built (``miss``).
CACHE_HEADER = "x-clearmon-cache"


@dataclass(frozen=True)
class _Entry:
    body: bytes
    media_type: str | None
    version: Hashable
    expires: float


class ResponseCache:
    """Answers per key, valid while their version holds and for at most ``ttl_s``.

    Parameters
    ----------
    ttl_s : float
        Longest life of an entry (s); 0 disables the cache.
    max_entries : int
        Entries kept at most (the least recently used go first).
    """

    def __init__(self, ttl_s: float, max_entries: int = 1024):
        if ttl_s < 0:
            raise ValueError(f"cache time-to-live must be >= 0 s, got {ttl_s}")
        if max_entries < 1:
            raise ValueError(f"cache size must be >= 1, got {max_entries}")
        self.ttl_s = float(ttl_s)
        self.max_entries = int(max_entries)
        self._lock = threading.Lock()
        self._entries: OrderedDict[Hashable, _Entry] = OrderedDict()
        self.hits = 0
        self.misses = 0

    @property
    def enabled(self) -> bool:
        """Whether answers are kept at all."""
        return self.ttl_s > 0

    def lookup(self, key: Hashable, version: Hashable) -> Response | None:
        """The cached answer of ``key`` if it was built at ``version`` and has not expired."""
        now = time.monotonic()
        with self._lock:
            e = self._entries.get(key)
            if e is None or e.version != version or now >= e.expires:
                if e is not None:
                    del self._entries[key]
                self.misses += 1
                return None
            self._entries.move_to_end(key)
            self.hits += 1
        return Response(e.body, media_type=e.media_type, headers={CACHE_HEADER: "hit"})

    def store(self, key: Hashable, version: Hashable, response: Response) -> None:
        """Keep ``response`` (if its status is 200 and it has a body) for ``key``."""
        if not self.enabled or response.status_code != 200:
            return
        body = bytes(response.body)
        entry = _Entry(body, response.media_type, version, time.monotonic() + self.ttl_s)
        with self._lock:
            self._entries[key] = entry
            self._entries.move_to_end(key)
            while len(self._entries) > self.max_entries:
                self._entries.popitem(last=False)

    def clear(self) -> None:
        """Forget every entry."""
        with self._lock:
            self._entries.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)


async def cached_answer(
    request: Request,
    cache: ResponseCache | None,
    version: Callable[[], Hashable],
    build: Callable[[], Response],
) -> Response:
    """Serve ``request`` from ``cache`` or build it (in the thread pool: it may block on
    monitor queries) and keep the answer.

    Parameters
    ----------
    request : starlette.requests.Request
        Keyed by its path and query string.
    cache : ResponseCache, optional
        None or disabled: always build.
    version : callable
        The record version of what the answer shows (see the module docstring), read before
        building so that a record arriving meanwhile voids the entry.
    build : callable
        Makes the answer; raises the API's errors for bad requests.
    """
    if cache is None or not cache.enabled:
        return await run_in_threadpool(build)
    key = (request.url.path, request.url.query)
    ver = version()
    hit = cache.lookup(key, ver)
    if hit is not None:
        return hit
    response = await run_in_threadpool(build)
    cache.store(key, ver, response)
    response.headers[CACHE_HEADER] = "miss"
    return response
