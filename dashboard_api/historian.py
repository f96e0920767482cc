"""The API's historian (``Settings.historian_url``): one per process, opened at the first
request that needs it and again after it could not be (a historian down at start-up is no
error: the requests that need it get 503 until it is back)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

from dashboard_api.errors import BadParameter, Unavailable
from service.historian.errors import HistorianConfigError, HistorianUnavailable
from service.historian.sql import SqlHistorian
from service.historian.url import open_historian

T = TypeVar("T")


class HistorianHolder:
    """Opens the historian at ``url`` once, thread-safely; :meth:`get` maps its errors."""

    def __init__(self, url: str) -> None:
        self.url = url
        self._lock = threading.Lock()
        self._historian: SqlHistorian | None = None

    def get(self) -> SqlHistorian:
        """The open historian.

        Raises
        ------
        Unavailable
            (503) if it cannot be reached.
        BadParameter
            (422) if the URL is refused.
        """
        with self._lock:
            if self._historian is None:
                try:
                    self._historian = open_historian(self.url)
                except HistorianUnavailable as exc:
                    raise Unavailable(f"historian unavailable: {exc}"[:2000]) from None
                except HistorianConfigError as exc:
                    raise BadParameter(str(exc)) from None
            return self._historian

    def close(self) -> None:
        """Close the historian if it was opened."""
        with self._lock:
            if self._historian is not None:
                self._historian.close()
                self._historian = None

    def ask(self, query: Callable[[SqlHistorian], T]) -> T:
        """``query(historian)``, its errors mapped: unavailable is 503, refused is 422.

        Raises
        ------
        Unavailable
            (503) if the historian cannot be reached.
        BadParameter
            (422) if the URL or the query is refused.
        """
        h = self.get()
        try:
            return query(h)
        except HistorianUnavailable as exc:
            raise Unavailable(f"historian unavailable: {exc}"[:2000]) from None
        except HistorianConfigError as exc:
            raise BadParameter(str(exc)) from None
