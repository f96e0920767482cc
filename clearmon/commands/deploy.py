"""``clearmon deploy``: credentials and Zenoh configs of a secured plant.

``clearmon deploy certs`` issues a plant CA and, per identity, a key, a certificate and a
password; ``clearmon deploy config`` writes the Zenoh JSON5 config of one process (TLS, its
credentials and, on a listener, the ACL of the identities allowed to connect). The work is
done in :mod:`service.security`; see ``docs/deploy.md``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

NAME = "deploy"
HELP = "credentials (CA, certificates, passwords) and Zenoh configs of a secured plant"

log = logging.getLogger(__name__)


def _names(text: str) -> list[str]:
    return [p.strip() for p in text.split(",") if p.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``clearmon deploy certs`` and ``clearmon deploy config`` to ``parser``."""
    sub = parser.add_subparsers(dest="deploy_command", metavar="WHAT")
    sub.required = True

    c = sub.add_parser(
        "certs",
        help="a CA and one key, certificate and password per name",
        description="Issue a plant CA (reused if DIR has one) and, per name, NAME.key, "
        "NAME.pem (CN = NAME) and NAME.password (kept if present).",
    )
    c.add_argument("--out", type=Path, required=True, metavar="DIR", help="credentials directory")
    c.add_argument(
        "--names", type=_names, required=True, metavar="NAME[,NAME...]", help="identities"
    )
    c.add_argument(
        "--hosts",
        type=_names,
        default=None,
        metavar="HOST[,HOST...]",
        help="DNS names and IP addresses in the certificates (default localhost,127.0.0.1)",
    )
    c.add_argument("--days", type=int, default=None, help="validity in days (default 825)")

    g = sub.add_parser(
        "config",
        help="the Zenoh JSON5 config of one process",
        description="Write the Zenoh config of one process: TLS endpoints, its certificate "
        "and password, and for a listener the identities that may connect with the "
        "deny-by-default access control of their roles.",
    )
    g.add_argument(
        "--role", required=True, choices=["router", "sensor", "monitor", "api", "notifier"]
    )
    g.add_argument("--name", required=True, help="the process's identity (a monitor's id)")
    g.add_argument("--certs", type=Path, required=True, metavar="DIR", help="credentials directory")
    g.add_argument("--machine", default=None, help="machine id (sensor and monitor roles)")
    g.add_argument(
        "--sensors",
        type=_names,
        default=[],
        metavar="S[,S...]",
        help="sensor role: the sensor ids it publishes (default: all)",
    )
    g.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="EP",
        help="tls/ endpoint to listen on (router default tls/127.0.0.1:7447; repeatable)",
    )
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="tls/ endpoint to connect to (default tls/127.0.0.1:7447; repeatable)",
    )
    g.add_argument(
        "--users",
        type=Path,
        default=None,
        metavar="FILE",
        help="identities file (TOML) of who may connect: required on a listener",
    )
    g.add_argument(
        "--no-mtls",
        action="store_true",
        help="server-side TLS only (default: mutual TLS, every process shows its certificate)",
    )
    g.add_argument(
        "--certs-as",
        default=None,
        metavar="DIR",
        help="where DIR is when the process runs, e.g. a container mount (default: DIR)",
    )
    g.add_argument("--mode", choices=["peer", "client", "router"], default=None, help="Zenoh mode")
    g.add_argument("--out", type=Path, required=True, metavar="FILE", help="JSON5 file to write")


def _split(values: list[str]) -> tuple[str, ...]:
    return tuple(p.strip() for v in values for p in v.split(",") if p.strip())


def run(args: argparse.Namespace) -> int:
    """Run ``clearmon deploy certs|config``; 2 on invalid input, naming the rule."""
    from service.security.certs import DEFAULT_DAYS, DEFAULT_HOSTS, write_credentials
    from service.security.identities import load_identities
    from service.security.zenoh_config import ProcessSpec, write_zenoh_config

    try:
        if args.deploy_command == "certs":
            files = write_credentials(
                args.out,
                args.names,
                args.hosts or DEFAULT_HOSTS,
                days=args.days or DEFAULT_DAYS,
            )
            for name, f in files.items():
                print(f"{name}: {f.certificate} {f.key} {f.password}")
            print(f"CA: {args.out / 'ca.pem'} (keep {args.out / 'ca.key'} off the plant)")
            return 0
        identities = tuple(load_identities(args.users)) if args.users else ()
        spec = ProcessSpec(
            role=args.role,
            name=args.name,
            credentials=args.certs,
            machine=args.machine,
            sensors=tuple(args.sensors),
            listen=_split(args.listen),
            connect=_split(args.connect),
            identities=identities,
            mtls=not args.no_mtls,
            credentials_as=args.certs_as,
            mode=args.mode,
        )
        for path in write_zenoh_config(spec, args.out):
            print(path)
        return 0
    except ValueError as exc:  # CredentialsError, IdentitiesError, ConfigError
        print(f"clearmon deploy {args.deploy_command}: {exc}", file=sys.stderr)
        return 2
