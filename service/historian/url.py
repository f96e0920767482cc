"""Open a historian from a URL: ``sqlite:///PATH`` (embedded, the default) or
``postgresql://...`` (a plant's server)."""

from __future__ import annotations

import urllib.parse
from collections.abc import Sequence

from .dialects import PostgresBackend, SqliteBackend
from .errors import HistorianConfigError
from .sql import SqlHistorian

#: URL schemes and what they open.
SCHEMES: tuple[str, ...] = ("sqlite", "postgresql", "postgres")
#: Query parameters of a ``sqlite:`` URL.
SQLITE_OPTIONS: tuple[str, ...] = ("busy_timeout_s",)


def sqlite_path(url: str) -> str:
    """The file of a ``sqlite:`` URL.

    ``sqlite:///relative/file.db`` (three slashes: relative to the working directory),
    ``sqlite:////absolute/file.db`` (four), ``sqlite:///:memory:`` (in memory).

    Raises
    ------
    HistorianConfigError
        Without a path, or with a host (``sqlite://host/...``).
    """
    parts = urllib.parse.urlsplit(url)
    if parts.netloc:
        raise HistorianConfigError(
            "url", "a sqlite URL has no host: sqlite:///relative.db or sqlite:////abs.db", url
        )
    path = urllib.parse.unquote(parts.path)
    if not path.startswith("/") or len(path) < 2:
        raise HistorianConfigError("url", "sqlite URL needs a file: sqlite:///PATH", url)
    return path[1:]


def open_historian(url: str, resolutions_s: Sequence[int] | None = None) -> SqlHistorian:
    """Open (and create if needed) the historian at ``url``.

    Parameters
    ----------
    url : str
        ``sqlite:///PATH[?busy_timeout_s=S]`` or ``postgresql://[user[:password]@]host[:port]/db
        [?param=value...]`` (libpq parameters, e.g. ``connect_timeout``, ``sslmode``).
    resolutions_s : sequence of int, optional
        Rollup resolutions (s) of a new database (default 60, 3600, 86400).

    Returns
    -------
    SqlHistorian

    Raises
    ------
    HistorianConfigError
        On an unsupported scheme, a malformed URL or an unknown option; naming the field
        and the rule.
    HistorianUnavailable
        If the database cannot be reached.

    Examples
    --------
    >>> h = open_historian("sqlite:///:memory:")
    >>> h.resolutions_s
    (60, 3600, 86400)
    >>> h.close()
    """
    kind, path, timeout = _parse(url)
    if kind == "sqlite":
        return SqlHistorian(SqliteBackend(path, busy_timeout_s=timeout), resolutions_s)
    return SqlHistorian(PostgresBackend(url), resolutions_s)


def check_url(url: str) -> None:
    """Check a historian URL without opening anything (what :func:`open_historian` refuses).

    Raises
    ------
    HistorianConfigError
        On an unsupported scheme, a malformed URL or an unknown option.
    """
    _parse(url)


def _parse(url: str) -> tuple[str, str, float]:
    """(``sqlite``, path, busy timeout) or (``postgresql``, url, 0)."""
    if not isinstance(url, str) or not url:
        raise HistorianConfigError("url", "must be a non-empty string", url)
    scheme = url.split(":", 1)[0].lower() if ":" in url else ""
    if scheme not in SCHEMES:
        raise HistorianConfigError(
            "url",
            f"scheme must be one of {', '.join(s + '://' for s in SCHEMES)} "
            "(sqlite:///PATH or postgresql://host/db)",
            url.split("@")[-1],
        )
    if scheme == "sqlite":
        path = sqlite_path(url)
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(url).query, keep_blank_values=True)
        unknown = sorted(set(query) - set(SQLITE_OPTIONS))
        if unknown:
            raise HistorianConfigError(
                "url",
                f"unknown sqlite option(s) {', '.join(unknown)}; known: "
                f"{', '.join(SQLITE_OPTIONS)}",
            )
        timeout = 30.0
        if "busy_timeout_s" in query:
            raw = query["busy_timeout_s"][-1]
            try:
                timeout = float(raw)
            except ValueError:
                timeout = -1.0
            if not timeout >= 0:
                raise HistorianConfigError("busy_timeout_s", "must be a number >= 0 (s)", raw)
        return "sqlite", path, timeout
    try:
        import psycopg.conninfo

        psycopg.conninfo.conninfo_to_dict(url)
    except psycopg.ProgrammingError as exc:
        raise HistorianConfigError("url", f"not a valid PostgreSQL URL: {exc}") from None
    return "postgresql", url, 0.0
