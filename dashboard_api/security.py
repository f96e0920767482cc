"""HTTP hardening of the API: ASGI middleware for body size, origin and security headers,
the trusted host names, and the per-address limit on login attempts.

Plain ASGI wrappers (Starlette's ``BaseHTTPMiddleware`` costs a task and a memory stream per
request). The order in :func:`dashboard_api.app.create_app`, outermost first: security
headers (so every answer, refusals included, carries them), trusted hosts (400), same origin
(403), body limit (413), then the routes. Authentication is a route dependency: routes that
need the token read their body only after it has passed (see ``routes/health.py``).
"""

from __future__ import annotations

import ipaddress
import json
import socket
import threading
import time
from collections import deque
from collections.abc import Iterable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: The Content-Security-Policy of every answer. The dashboard loads only its own scripts
#: (no inline script, no ``eval``); plotly sets inline styles on its SVG, hence
#: ``style-src 'unsafe-inline'``; nothing may frame the pages.
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; connect-src 'self'; font-src 'self' data:; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)

#: HSTS when serving TLS: one year (the usual preload floor), sub-domains not included
#: (the API may share a host name with other services).
STRICT_TRANSPORT_SECURITY = "max-age=31536000"

#: Methods that change state: their ``Origin`` must be the API's own.
MUTATING_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})

#: Host names always trusted for a loopback bind.
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def _headers(scope: Scope) -> dict[bytes, bytes]:
    return {k.lower(): v for k, v in scope.get("headers", ())}


async def _send_error(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


def host_name(host_header: str) -> str:
    """The host name of a ``Host`` header value, lower case, without port or brackets.

    >>> host_name("[::1]:8000"), host_name("Example.org:80"), host_name("localhost")
    ('::1', 'example.org', 'localhost')
    """
    h = host_header.strip().lower()
    if h.startswith("["):
        end = h.find("]")
        return h[1:end] if end > 0 else h
    if h.count(":") == 1:
        h = h.split(":", 1)[0]
    return h.rstrip(".")


def trusted_hosts(bind_host: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """The host names a request may name in its ``Host`` header.

    Parameters
    ----------
    bind_host : str
        The address the API binds (``Settings.host``). A loopback bind trusts the loopback
        names; a wildcard bind (``0.0.0.0``, ``::``) also trusts this machine's host names and
        the addresses they resolve to; any other bind trusts that address and the loopback
        names.
    extra : iterable of str
        Names configured with ``--allowed-host`` (``Settings.allowed_hosts``).

    Returns
    -------
    frozenset of str
        Lower-case names without ports; compared with :func:`host_name` of the header.
    """
    names = {host_name(bind_host), *LOOPBACK_NAMES}
    try:
        wildcard = ipaddress.ip_address(bind_host.strip("[]")).is_unspecified
    except ValueError:
        wildcard = False
    if wildcard:
        for name in {socket.gethostname(), socket.getfqdn()}:
            if not name:
                continue
            names.add(name.lower())
            try:
                for info in socket.getaddrinfo(name, None):
                    names.add(str(info[4][0]).lower())
            except OSError:
                pass
    names.update(host_name(h) for h in extra)
    names.discard("")
    return frozenset(names)


class SecurityHeaders:
    """ASGI middleware: security headers on every HTTP answer that does not set them.

    ``X-Content-Type-Options: nosniff``, the :data:`CONTENT_SECURITY_POLICY`,
    ``X-Frame-Options: DENY`` (older browsers), ``Referrer-Policy: no-referrer``,
    ``Cross-Origin-Opener-Policy: same-origin`` and, when serving TLS,
    ``Strict-Transport-Security``.
    """

    def __init__(self, app: ASGIApp, *, tls: bool = False) -> None:
        self.app = app
        extra = [
            (b"x-content-type-options", b"nosniff"),
            (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
            (b"x-frame-options", b"DENY"),
            (b"referrer-policy", b"no-referrer"),
            (b"cross-origin-opener-policy", b"same-origin"),
        ]
        if tls:
            extra.append((b"strict-transport-security", STRICT_TRANSPORT_SECURITY.encode()))
        self._extra = extra

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                present = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in self._extra if k not in present]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class TrustedHosts:
    """ASGI middleware: 400 for a request whose ``Host`` names no trusted host.

    Defeats DNS rebinding: a page of ``attacker.example`` whose name the attacker re-points at
    the API's address still sends ``Host: attacker.example``.
    """

    def __init__(self, app: ASGIApp, *, allowed: frozenset[str]) -> None:
        self.app = app
        self.allowed = allowed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        raw = _headers(scope).get(b"host", b"").decode("latin-1")
        if host_name(raw) not in self.allowed:
            if scope["type"] == "http":
                await _send_error(
                    send,
                    400,
                    f"untrusted Host header {raw[:100]!r}: start the API with "
                    "--allowed-host NAME to serve it under that name",
                )
            return
        await self.app(scope, receive, send)


class SameOrigin:
    """ASGI middleware: 403 for a state-changing request from another origin.

    For a ``POST``, ``PUT``, ``PATCH`` or ``DELETE``:

    - ``Sec-Fetch-Site`` (Fetch Metadata, sent by every current browser) other than
      ``same-origin`` or ``none`` (typed by the user) is refused: ``cross-site`` and
      ``same-site`` (another origin of the site) alike;
    - an ``Origin`` that is not ``scheme://host`` of the request itself is refused, and so is
      ``Origin: null``, except from the page's own origin: under the API's
      ``Referrer-Policy: no-referrer`` a browser sends ``null`` for its same-origin form posts
      (Fetch, "serializing a request origin"), and says ``Sec-Fetch-Site: same-origin`` then.

    Requests with neither header (command-line clients, which a web page cannot drive)
    pass: browsers send ``Origin`` on every ``POST``.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method", "GET") not in MUTATING_METHODS:
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        origin = headers.get(b"origin")
        site = headers.get(b"sec-fetch-site", b"").decode("latin-1").lower()
        if site not in ("", "same-origin", "none"):
            await _send_error(send, 403, f"cross-origin request refused (Sec-Fetch-Site {site})")
            return
        if origin is not None:
            given = origin.decode("latin-1").lower().rstrip("/")
            own = f"{scope.get('scheme', 'http')}://{headers.get(b'host', b'').decode('latin-1')}"
            same = given == own.lower() or (given == "null" and site == "same-origin")
            if not same:
                await _send_error(
                    send, 403, f"cross-origin request refused (Origin {given[:100]!r})"
                )
                return
        await self.app(scope, receive, send)


class BodyTooLarge(Exception):
    """Raised into the app when a streamed body passes the limit."""


class BodyLimit:
    """ASGI middleware: at most ``max_bytes`` of request body, else 413.

    A declared ``Content-Length`` over the limit is refused before anything is read; a
    streamed (chunked) body is counted as it arrives and the request is cut at the limit.
    """

    def __init__(self, app: ASGIApp, *, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _detail(self) -> str:
        return f"request body over the limit of {self.max_bytes} bytes"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _headers(scope).get(b"content-length")
        if declared is not None:
            try:
                n = int(declared)
            except ValueError:
                await _send_error(send, 400, "malformed Content-Length header")
                return
            if n > self.max_bytes:
                await _send_error(send, 413, self._detail())
                return
        seen = 0
        started = False

        async def counted_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise BodyTooLarge
            return message

        async def tracked_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counted_receive, tracked_send)
        except BodyTooLarge:
            if not started:
                await _send_error(send, 413, self._detail())


class LoginLimiter:
    """At most ``per_minute`` login attempts per client address in any 60 s.

    Parameters
    ----------
    per_minute : int
        Attempts allowed per address per sliding minute.
    max_clients : int
        Addresses tracked at most; the oldest are forgotten first (bounded memory).
    """

    WINDOW_S = 60.0

    def __init__(self, per_minute: int, max_clients: int = 10_000) -> None:
        self.per_minute = per_minute
        self.max_clients = max_clients
        self._attempts: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def allow(self, client: str, now: float | None = None) -> float:
        """Record an attempt of ``client``; 0 if allowed, else the seconds to wait."""
        t = time.monotonic() if now is None else now
        with self._lock:
            q = self._attempts.pop(client, None) or deque()
            while q and t - q[0] >= self.WINDOW_S:
                q.popleft()
            if len(q) >= self.per_minute:
                self._attempts[client] = q
                return max(self.WINDOW_S - (t - q[0]), 0.001)
            q.append(t)
            self._attempts[client] = q  # re-inserted: the dict keeps recency order
            while len(self._attempts) > self.max_clients:
                self._attempts.pop(next(iter(self._attempts)))
            return 0.0


__all__ = [
    "CONTENT_SECURITY_POLICY",
    "BodyLimit",
    "LoginLimiter",
    "SameOrigin",
    "SecurityHeaders",
    "TrustedHosts",
    "host_name",
    "trusted_hosts",
]
