"""The trend queryables of a monitor: a bearing's trend history answered on
``clearmon/<machine>/<bearing>/trend`` (:func:`trend_handler`).

The query's parameters are checked by :func:`service.history.parse_trend_query` (a bad one is
an error reply naming the parameter); the answer is the history's JSON page, sent as it is.
"""

from __future__ import annotations

from collections.abc import Callable

from service.history import TrendHistory, TrendQueryError, parse_trend_query
from service.zenoh_io import QueryRequest

__all__ = ["trend_handler"]


def trend_handler(
    history: TrendHistory, bearing: str
) -> Callable[[QueryRequest], tuple[bool, bytes | str]]:
    """The queryable handler of one bearing's trend.

    Parameters
    ----------
    history : TrendHistory
        The monitor's trend store.
    bearing : str
        The bearing whose trend the handler serves.

    Returns
    -------
    callable
        ``handler(request) -> (ok, payload or error message)``, as
        :meth:`service.zenoh_io.Node.queryable` takes it.
    """

    def handler(req: QueryRequest) -> tuple[bool, bytes | str]:
        try:
            q = parse_trend_query(req.as_dict())
        except TrendQueryError as exc:
            return False, str(exc)
        return True, history.query_json(bearing, q)

    return handler
