"""``clearmon api``: serve the REST API and the web dashboard (FastAPI on uvicorn)."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import threading
from typing import TYPE_CHECKING, Any

from clearmon.commands._common import add_transport_arguments, transport_options

if TYPE_CHECKING:
    from dashboard_api.settings import Settings
    from service.zenoh_io import TransportOptions

NAME = "api"
HELP = "serve the REST API and web dashboard over the monitors (Zenoh)"

log = logging.getLogger(__name__)

#: Environment variable read for the token when ``--token`` is not given.
TOKEN_ENV = "CLEARMON_API_TOKEN"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``clearmon api`` flags to ``parser``."""
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    parser.add_argument(
        "--token",
        default=None,
        help=f"bearer token guarding every route but /healthz (default: ${TOKEN_ENV}, if set)",
    )
    parser.add_argument(
        "--allow-insecure",
        action="store_true",
        help="allow binding a non-loopback address without a token",
    )
    parser.add_argument(
        "--allowed-host",
        action="append",
        default=[],
        metavar="NAME",
        help="also serve requests whose Host header names NAME (repeatable; the bound "
        "address and the loopback names always are): the name users type, behind a proxy",
    )
    parser.add_argument(
        "--max-body-bytes",
        type=int,
        default=64 * 1024,
        metavar="N",
        help="largest request body in bytes (default 65536; larger ones get 413)",
    )
    parser.add_argument(
        "--query-timeout",
        type=float,
        default=2.0,
        metavar="S",
        help="seconds to wait for monitors' replies (default 2)",
    )
    parser.add_argument(
        "--cache-s",
        type=float,
        default=2.0,
        metavar="S",
        help="serve a bearing's trend/health answer again for up to S seconds while no new "
        "record of it arrives (default 2; 0: off)",
    )
    parser.add_argument(
        "--tls-cert",
        default=None,
        metavar="FILE",
        help="serve HTTPS with this certificate (PEM; e.g. NAME.pem of `clearmon deploy certs`)",
    )
    parser.add_argument(
        "--tls-key", default=None, metavar="FILE", help="private key of --tls-cert (PEM)"
    )
    parser.add_argument(
        "--historian",
        default=None,
        metavar="URL",
        help="read trends from this historian (sqlite:///PATH or postgresql://host/db; "
        "docs/historian.md): any range, rolled up to ?max_points= with min/mean/max per bucket",
    )
    add_transport_arguments(parser)


def serve(
    settings: Settings,
    transport: TransportOptions,
    tls: tuple[str, str] | None = None,
) -> int:
    """Run the API until interrupted.

    Parameters
    ----------
    settings : dashboard_api.settings.Settings
        Host, port, token and limits; the bind is checked first.
    transport : service.zenoh_io.TransportOptions
        How to join the Zenoh network.
    tls : (str, str), optional
        Certificate and key files: serve HTTPS (uvicorn's ``ssl_certfile``, ``ssl_keyfile``)
        instead of HTTP, so the bearer token never travels in clear.

    Returns
    -------
    int
        0 after a clean shutdown.

    Raises
    ------
    dashboard_api.errors.InsecureBindError
        For a non-loopback host without a token or ``allow_insecure``.
    """
    import uvicorn

    from dashboard_api.app import create_app
    from dashboard_api.settings import check_bind
    from dashboard_api.zenoh_client import MonitorClient
    from service.zenoh_io import build_config, open_session

    check_bind(settings)
    # Join the Zenoh network before uvicorn owns the signals: a client waiting for its router
    # must still stop on SIGTERM (docker stop) or Ctrl-C.
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda _s, _f: stop.set())
        for sig in (signal.SIGTERM, signal.SIGINT)
    }
    try:
        session = open_session(build_config(transport), stop)
    except KeyboardInterrupt:
        log.info("api stopped while joining the Zenoh network")
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    client = MonitorClient(session, timeout_s=settings.query_timeout_s, owns_session=True)
    try:
        app = create_app(settings, client)
        host, port = settings.host, settings.port
        shown = f"[{host}]" if ":" in host else host
        log.info("dashboard at %s://%s:%d/", "https" if tls else "http", shown, port)
        ssl: dict[str, Any] = {"ssl_certfile": tls[0], "ssl_keyfile": tls[1]} if tls else {}
        # open event streams never end by themselves: give them 3 s at shutdown, then cancel
        uvicorn.run(
            app,
            host=host,
            port=port,
            log_level="warning",
            access_log=False,
            timeout_graceful_shutdown=3,
            **ssl,
        )
    finally:
        client.close()
    return 0


def run(args: argparse.Namespace) -> int:
    """Parse the flags into settings and serve; 2 on a refused bind or bad settings."""
    from pydantic import ValidationError

    from dashboard_api.errors import InsecureBindError
    from dashboard_api.settings import build_settings
    from service.historian.errors import HistorianConfigError
    from service.historian.url import check_url

    token = args.token if args.token is not None else os.environ.get(TOKEN_ENV) or None
    if (args.tls_cert is None) != (args.tls_key is None):
        log.error("--tls-cert and --tls-key go together")
        return 2
    tls = None
    if args.tls_cert is not None:
        for f in (args.tls_cert, args.tls_key):
            if not os.access(f, os.R_OK):
                log.error("cannot read %s", f)
                return 2
        tls = (args.tls_cert, args.tls_key)
    if args.historian is not None:
        try:
            check_url(args.historian)
        except HistorianConfigError as exc:
            log.error("%s", exc)
            return 2
    try:
        settings = build_settings(
            host=args.host,
            port=args.port,
            token=token,
            allow_insecure=args.allow_insecure,
            query_timeout_s=args.query_timeout,
            cache_s=args.cache_s,
            allowed_hosts=tuple(args.allowed_host),
            max_body_bytes=args.max_body_bytes,
            tls=tls is not None,
            historian_url=args.historian,
        )
        return serve(settings, transport_options(args, serve=False), tls)
    except InsecureBindError as exc:
        log.error("%s", exc)
        return 2
    except ValidationError as exc:
        for err in exc.errors():
            log.error("bad setting %s: %s", ".".join(map(str, err["loc"])), err["msg"])
        return 2
