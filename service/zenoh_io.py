"""The Zenoh edge: session configuration, and the few verbs the rest of clearmon uses.

Only this module (in ``service``) imports ``zenoh``. The monitor, the publisher and the
benchmarks talk to the network through :class:`Node`, a thin owner of one session that
declares subscribers (callbacks receiving ``bytes``), publishers (reliable, congestion control
BLOCK by default), queryables (a handler returning a reply or an error message), liveliness
tokens and queries.

The default configuration is **loopback only**: peer mode, multicast and gossip scouting off,
and either a listener on ``tcp/127.0.0.1:7447`` (processes that serve: the monitor) or a
connection to it (processes that feed or ask: the simulator, replay, the API). Peers retry a
connection that is not up yet, so start order does not matter. Nothing listens on other
interfaces unless an endpoint says so (``--listen tcp/0.0.0.0:7447``).

Sessions must always be closed (an unclosed session can hang the interpreter at exit):
:class:`Node` is a context manager, and :func:`open_node` is the way to get one.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

log = logging.getLogger(__name__)

#: Endpoint used when no ``--listen`` / ``--connect`` is given.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MODES: tuple[str, ...] = ("peer", "client", "router")
#: How long a BLOCK publisher may wait for a congested link before Zenoh closes it (us);
#: Zenoh's default is 5 s.
BLOCK_WAIT_BEFORE_CLOSE_US = 60_000_000
#: Connection retry of the default configuration: first retry after 0.25 s, then at most every
#: 1 s, so that a restarted monitor or router is found again within about a second.
CONNECT_RETRY: dict[str, float] = {
    "period_init_ms": 250,
    "period_max_ms": 1000,
    "period_increase_factor": 2,
}


@dataclass(frozen=True)
class TransportOptions:
    """How a process joins the Zenoh network.

    Attributes
    ----------
    mode : str, optional
        ``peer``, ``client`` or ``router``. None: the config file's mode if a file is given
        (Zenoh's default, ``peer``, if the file has none), else ``peer``.
    listen, connect : tuple of str
        Endpoints such as ``tcp/127.0.0.1:7447``. When both are empty and no config file is
        given, the role decides: ``serve`` listens on :data:`DEFAULT_ENDPOINT`, otherwise the
        process connects to it.
    config_file : str, optional
        A Zenoh JSON5 configuration file; explicit flags override its values.
    serve : bool
        Role used for the default endpoint (see above).
    """

    mode: str | None = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    serve: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def endpoints(self) -> tuple[list[str], list[str]]:
        """Listen and connect endpoints after applying the default role."""
        listen, connect = list(self.listen), list(self.connect)
        if not listen and not connect and self.config_file is None:
            if self.serve:
                listen = [DEFAULT_ENDPOINT]
            else:
                connect = [DEFAULT_ENDPOINT]
        return listen, connect


def loopback_options(port: int, *, serve: bool) -> TransportOptions:
    """Options for a process on ``tcp/127.0.0.1:port`` (listening if ``serve``, else connecting)."""
    ep = f"tcp/127.0.0.1:{int(port)}"
    return TransportOptions(listen=(ep,) if serve else (), connect=() if serve else (ep,))


def build_config(opts: TransportOptions) -> zenoh.Config:
    """Build a Zenoh configuration from transport options.

    Parameters
    ----------
    opts : TransportOptions

    Returns
    -------
    zenoh.Config
        Scouting by multicast and gossip is always off unless the config file turns it on;
        endpoints default to loopback (see :class:`TransportOptions`).

    Raises
    ------
    ValueError
        Unknown mode, or an unreadable config file.
    """
    if opts.mode is not None and opts.mode not in MODES:
        raise ValueError(f"mode {opts.mode!r} must be one of {', '.join(MODES)}")
    listen, connect = opts.endpoints()
    if opts.config_file is not None:
        path = Path(opts.config_file)
        try:
            cfg = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises its own error type
            raise ValueError(f"{path}: cannot load Zenoh config: {exc}") from None
        if opts.mode is not None:
            cfg.insert_json5("mode", json.dumps(opts.mode))
        if listen:
            cfg.insert_json5("listen/endpoints", json.dumps(listen))
        if connect:
            cfg.insert_json5("connect/endpoints", json.dumps(connect))
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps(opts.mode or "peer"))
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("scouting/gossip/enabled", "false")
        # reconnect to a restarted peer or router within ~1 s (Zenoh's default backs off to 4 s)
        cfg.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
        # with congestion control BLOCK, Zenoh closes a link whose queue stays blocked for
        # 5 s, losing every frame in flight: a monitor busy for a few seconds must throttle
        # its publishers, not cut them off
        cfg.insert_json5(
            "transport/link/tx/queue/congestion_control/block/wait_before_close",
            str(BLOCK_WAIT_BEFORE_CLOSE_US),
        )
    for key, value in opts.extra.items():
        cfg.insert_json5(key, json.dumps(value))
    return cfg


# ---- the node -------------------------------------------------------------------------------
class FramePublisher:
    """A declared publisher on one key (reliable; congestion control BLOCK by default)."""

    def __init__(self, pub: Any):
        self._pub = pub

    def put(self, payload: bytes | bytearray) -> None:
        """Publish one payload (blocks while the network is congested, with BLOCK)."""
        self._pub.put(payload)

    @property
    def matching(self) -> bool:
        """Whether at least one subscriber matches the key right now."""
        return bool(self._pub.matching_status.matching)

    def undeclare(self) -> None:
        """Release the publisher."""
        try:
            self._pub.undeclare()
        except Exception:  # already closed with the session
            log.debug("publisher undeclare failed", exc_info=True)


class QueryRequest:
    """What a queryable handler sees of a query: its key and parameters."""

    def __init__(self, key: str, params: list[tuple[str, str]], payload: bytes | None = None):
        self.key = key
        self.params = params
        #: The query's payload, if it carried one (a JSON request body).
        self.payload = payload

    def as_dict(self) -> dict[str, str]:
        """Parameters as a dict (last value wins)."""
        return dict(self.params)


#: A queryable handler returns ``(True, payload)`` to reply, or ``(False, message)`` to reply
#: with an error.
QueryHandler = Callable[[QueryRequest], tuple[bool, bytes | str]]


@dataclass(frozen=True)
class QueryReply:
    """One reply to :meth:`Node.get`: ``ok`` and the payload (the error message if not ok)."""

    ok: bool
    key: str | None
    payload: bytes


def open_session(cfg: Any, stop: threading.Event | None = None) -> Any:
    """``zenoh.open`` in a helper thread, so that signals (SIGTERM, Ctrl-C) are handled while
    a client waits for its router: the native call would otherwise hold the main thread.
    Setting ``stop`` (e.g. from a signal handler) abandons the wait with KeyboardInterrupt."""
    box: dict[str, Any] = {}
    done = threading.Event()

    def target() -> None:
        try:
            box["session"] = zenoh.open(cfg)
        except BaseException as exc:  # handed to the caller below
            box["error"] = exc
        finally:
            done.set()

    t = threading.Thread(target=target, name="zenoh-open", daemon=True)
    t.start()
    try:
        while not done.wait(0.2):
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt("stopped while joining the Zenoh network")
    except BaseException:
        # Interrupted while waiting: close the session if it opens after all.
        def closer() -> None:
            done.wait()
            if "session" in box:
                box["session"].close()

        threading.Thread(target=closer, name="zenoh-open-cancel", daemon=True).start()
        raise
    if "error" in box:
        raise box["error"]
    return box["session"]


class Node:
    """One Zenoh session and the entities declared on it; close it (or use ``with``).

    Parameters
    ----------
    opts : TransportOptions
        How to join the network.
    """

    def __init__(self, opts: TransportOptions, stop: threading.Event | None = None):
        self.opts = opts
        self._session = open_session(build_config(opts), stop)
        self._entities: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False

    # -- context manager
    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def zid(self) -> str:
        """The session's Zenoh id."""
        return str(self._session.zid())

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            entities, self._entities = self._entities, []
        for ent in reversed(entities):
            try:
                ent.undeclare()
            except Exception:
                log.debug("undeclare failed", exc_info=True)
        try:
            self._session.close()
        except Exception:
            log.warning("closing the Zenoh session failed", exc_info=True)

    def _keep(self, ent: Any) -> Any:
        with self._lock:
            self._entities.append(ent)
        return ent

    # -- verbs
    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> None:
        """Call ``callback(key, payload_bytes)`` on a Zenoh thread for every sample.

        The callback must return quickly (hand the bytes to a queue); exceptions are logged.
        """

        def _cb(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception:
                log.exception("subscriber callback on %s failed", key_expr)

        self._keep(self._session.declare_subscriber(key_expr, _cb))

    def publisher(self, key_expr: str, *, block: bool = True) -> FramePublisher:
        """Declare a reliable publisher (congestion control BLOCK unless ``block=False``)."""
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        pub = self._session.declare_publisher(
            key_expr, congestion_control=cc, reliability=zenoh.Reliability.RELIABLE
        )
        self._keep(pub)
        return FramePublisher(pub)

    def put(self, key_expr: str, payload: bytes | str, *, block: bool = False) -> None:
        """Publish one payload without declaring a publisher."""
        data = payload.encode() if isinstance(payload, str) else payload
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        self._session.put(key_expr, data, congestion_control=cc)

    def queryable(self, key_expr: str, handler: QueryHandler) -> None:
        """Serve queries on ``key_expr`` with ``handler`` (runs on a Zenoh thread; keep it short).

        A handler exception becomes an error reply naming the exception.
        """

        concrete = "*" not in key_expr and "$" not in key_expr

        def _cb(query: zenoh.Query) -> None:
            key = str(query.key_expr)
            # reply on the queryable's own key, so that replies of several queryables to one
            # wildcard query are not consolidated into one
            reply_key = key_expr if concrete else key
            try:
                body = query.payload
                req = QueryRequest(
                    key,
                    # zenoh's stub declares Parameters.__iter__ as returning the list itself
                    [(str(k), str(v)) for k, v in query.parameters],  # type: ignore[attr-defined]
                    None if body is None else body.to_bytes(),
                )
                ok, payload = handler(req)
            except Exception as exc:
                log.exception("queryable %s failed", key_expr)
                ok, payload = False, f"internal error: {type(exc).__name__}: {exc}"
            data = payload.encode() if isinstance(payload, str) else payload
            try:
                if ok:
                    query.reply(reply_key, data)
                else:
                    query.reply_err(data)
            except Exception:
                log.warning("replying to a query on %s failed", key, exc_info=True)

        self._keep(self._session.declare_queryable(key_expr, _cb))

    def liveliness_token(self, key_expr: str) -> None:
        """Hold a liveliness token on ``key_expr`` until the node closes."""
        self._keep(self._session.liveliness().declare_token(key_expr))

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> None:
        """Call ``callback(key, alive)`` on a Zenoh thread when a liveliness token matching
        ``key_expr`` appears (``True``; the tokens present at the call included) or is
        withdrawn (``False``). Exceptions are logged."""

        def _cb(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.kind != zenoh.SampleKind.DELETE)
            except Exception:
                log.exception("liveliness callback on %s failed", key_expr)

        self._keep(self._session.liveliness().declare_subscriber(key_expr, _cb, history=True))

    def alive(self, key_expr: str, timeout_s: float = 2.0) -> list[str]:
        """Keys of the liveliness tokens currently matching ``key_expr``."""
        out = []
        for reply in self._session.liveliness().get(key_expr, timeout=timeout_s):
            if reply.ok is not None:
                out.append(str(reply.ok.key_expr))
        return out

    def get(
        self,
        key_expr: str,
        params: dict[str, Any] | None = None,
        timeout_s: float = 5.0,
        payload: bytes | None = None,
    ) -> list[QueryReply]:
        """Query ``key_expr`` with ``params`` (and a ``payload``) and collect the replies."""
        sel = zenoh.Selector(
            key_expr, zenoh.Parameters({k: str(v) for k, v in (params or {}).items()})
        )
        out: list[QueryReply] = []
        for reply in self._session.get(sel, timeout=timeout_s, payload=payload):
            if reply.ok is not None:
                out.append(QueryReply(True, str(reply.ok.key_expr), reply.ok.payload.to_bytes()))
            else:
                out.append(QueryReply(False, None, reply.err.payload.to_bytes()))
        return out


@contextmanager
def open_node(opts: TransportOptions, stop: threading.Event | None = None) -> Iterator[Node]:
    """Open a :class:`Node` (abandoned if ``stop`` is set while joining) and always close it."""
    node = Node(opts, stop)
    try:
        yield node
    finally:
        node.close()


def transport_from_args(args: Any, *, serve: bool) -> TransportOptions:
    """Transport options from parsed ``--mode/--listen/--connect/--zenoh-config`` flags.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a parser extended with ``clearmon.commands._common.add_transport_arguments``.
    serve : bool
        Role for the default endpoint (see :class:`TransportOptions`).
    """
    return TransportOptions(
        mode=getattr(args, "mode", None),
        listen=split_endpoints(getattr(args, "listen", None) or ()),
        connect=split_endpoints(getattr(args, "connect", None) or ()),
        config_file=getattr(args, "zenoh_config", None),
        serve=serve,
    )


def split_endpoints(values: Sequence[str]) -> tuple[str, ...]:
    """Flatten repeated or comma-separated endpoint flags."""
    out: list[str] = []
    for v in values:
        out.extend(p.strip() for p in v.split(",") if p.strip())
    return tuple(out)


def free_local_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (for loopback endpoints in tests and demos)."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])
