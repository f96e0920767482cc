"""The Zenoh JSON5 config of one process of a secured plant.

Every link is TLS (``tls/`` endpoints only) with the plant CA as the only root; with mutual
TLS (the default) each side also presents its certificate. Every process authenticates with
its Zenoh user name and password (``transport/auth/usrpwd``). A *listener* (the router, or a
monitor that sensors and the API connect to directly) also gets the user/password dictionary
of the identities allowed to connect and the deny-by-default ``access_control`` of their
roles (:mod:`service.security.acl`). Multicast and gossip scouting are off and shared memory
is off (payloads travel over the TLS link only).

Modes: ``router`` for the router; a process that listens is a ``peer``; a process that only
connects is a ``client`` that waits for its listener (``connect/timeout_ms: -1``). The
command line's ``--mode`` still overrides the file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from schemas.errors import ConfigError as SchemaConfigError
from schemas.errors import SchemaError
from service.security.acl import access_control
from service.security.certs import CredentialsError, identity_files
from service.security.identities import IdentitiesError, Identity, make_identity

#: Endpoint of a listener, and of the listener a process connects to, when none is given.
DEFAULT_TLS_ENDPOINT = "tls/127.0.0.1:7447"
#: Suffix of a listener's user/password dictionary in the credentials directory.
DICTIONARY_SUFFIX = ".users"


class ConfigError(SchemaConfigError):
    """A process config that cannot be generated (the message names the rule).

    The one configuration error of the project (:class:`schemas.errors.ConfigError`), raised
    with a message instead of a list of (field, rule) problems.
    """

    def __init__(self, message: str):
        self.source = "zenoh config"
        self.problems = [("", message)]
        SchemaError.__init__(self, message)


@dataclass(frozen=True)
class ProcessSpec:
    """What one process's config is generated from.

    Attributes
    ----------
    role : {"router", "sensor", "monitor", "api", "notifier"}
    name : str
        The process's identity (its files in ``credentials``; a monitor's ``--monitor-id``).
    credentials : Path
        Credentials directory of :func:`service.security.certs.write_credentials`.
    machine : str, optional
        Sensors and monitors: their machine.
    sensors : tuple of str
        Sensors: the sensor ids it publishes (empty: all).
    listen, connect : tuple of str
        ``tls/`` endpoints; defaults in the module docstring.
    identities : tuple of Identity
        Who may connect (a listener needs them; a process that does not listen refuses them).
    mtls : bool
        Mutual TLS (both sides present certificates; subjects match the common name too).
    credentials_as : str, optional
        Where the credentials directory is when the process runs (e.g. a container mount);
        default: ``credentials``, absolute.
    mode : str, optional
        Zenoh mode instead of the default of the role.
    """

    role: str
    name: str
    credentials: Path
    machine: str | None = None
    sensors: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    identities: tuple[Identity, ...] = field(default_factory=tuple)
    mtls: bool = True
    credentials_as: str | None = None
    mode: str | None = None

    def own_identity(self) -> Identity:
        """The process's own identity (validates role, name, machine and sensors)."""
        machine = self.machine if self.role in ("sensor", "monitor") else None
        return make_identity(self.name, self.role, machine, self.sensors)

    def endpoints(self) -> tuple[list[str], list[str]]:
        """Listen and connect endpoints after the defaults of the role."""
        listen, connect = list(self.listen), list(self.connect)
        if self.role == "router" and not listen:
            listen = [DEFAULT_TLS_ENDPOINT]
        if not listen and not connect:
            connect = [DEFAULT_TLS_ENDPOINT]
        return listen, connect


def _check_endpoints(eps: Sequence[str], what: str) -> None:
    for ep in eps:
        if not ep.startswith("tls/") or len(ep) <= 4:
            raise ConfigError(f"{what} endpoint {ep!r} is not TLS: every link is tls/<host>:<port>")


def dictionary_path(credentials: Path, name: str) -> Path:
    """Path of listener ``name``'s user/password dictionary in the credentials directory."""
    return Path(credentials) / f"{name}{DICTIONARY_SUFFIX}"


def dictionary_text(credentials: Path, identities: Sequence[Identity]) -> str:
    """The ``user:password`` lines Zenoh reads, passwords from the credentials directory.

    Raises
    ------
    service.security.certs.CredentialsError
        If an identity has no password file there.
    """
    lines = []
    for ident in identities:
        files = identity_files(credentials, ident.name)
        if not files.password.exists():
            raise CredentialsError(
                f"{files.password} missing: issue {ident.name!r} with `clearmon deploy certs`"
            )
        lines.append(f"{ident.name}:{files.read_password()}")
    return "\n".join(lines) + "\n"


def zenoh_config(spec: ProcessSpec) -> dict[str, Any]:
    """The Zenoh config of one process, as a dict (JSON-serialisable).

    Parameters
    ----------
    spec : ProcessSpec

    Returns
    -------
    dict
        Loadable by ``zenoh.Config.from_json5(json.dumps(cfg))``.

    Raises
    ------
    ConfigError
        Non-TLS endpoints, a listener without identities, identities on a process that does
        not listen, or an invalid own identity.
    service.security.certs.CredentialsError
        Missing credentials files of the process or of an identity.
    """
    from service.zenoh_io import BLOCK_WAIT_BEFORE_CLOSE_US, CONNECT_RETRY, MODES

    try:
        spec.own_identity()
    except IdentitiesError as exc:
        raise ConfigError(str(exc)) from None
    listen, connect = spec.endpoints()
    _check_endpoints(listen, "listen")
    _check_endpoints(connect, "connect")
    if listen and not spec.identities:
        raise ConfigError(
            f"{spec.name} listens on {', '.join(listen)}: give the identities that may connect "
            "(--users FILE); a listener without them would admit anyone the CA signed"
        )
    if spec.identities and not listen:
        raise ConfigError(f"{spec.name} does not listen: identities (--users) are for listeners")
    mode = spec.mode or ("router" if spec.role == "router" else "peer" if listen else "client")
    if mode not in MODES:
        raise ConfigError(f"mode {mode!r} must be one of {', '.join(MODES)}")

    files = identity_files(spec.credentials, spec.name)
    for f in (files.ca, files.certificate, files.key, files.password):
        if not f.exists():
            raise CredentialsError(f"{f} missing: run `clearmon deploy certs --names {spec.name}`")
    where = Path(spec.credentials_as) if spec.credentials_as else Path(spec.credentials).resolve()
    at = identity_files(where, spec.name)

    tls: dict[str, Any] = {
        "root_ca_certificate": str(at.ca),
        "enable_mtls": spec.mtls,
        "verify_name_on_connect": True,
        "close_link_on_expiration": True,
    }
    if listen:
        tls["listen_private_key"] = str(at.key)
        tls["listen_certificate"] = str(at.certificate)
    if connect and spec.mtls:
        tls["connect_private_key"] = str(at.key)
        tls["connect_certificate"] = str(at.certificate)
    usrpwd: dict[str, Any] = {"user": spec.name, "password": files.read_password()}
    if spec.identities:
        dictionary_text(spec.credentials, spec.identities)  # every identity has a password
        usrpwd["dictionary_file"] = str(dictionary_path(where, spec.name))

    cfg: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect, "retry": dict(CONNECT_RETRY)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "shared_memory": {"enabled": False},
            "auth": {"usrpwd": usrpwd},
            "link": {
                "tls": tls,
                "tx": {
                    "queue": {
                        "congestion_control": {
                            "block": {"wait_before_close": BLOCK_WAIT_BEFORE_CLOSE_US}
                        }
                    }
                },
            },
        },
    }
    if mode == "client":
        cfg["connect"]["timeout_ms"] = -1
    if spec.identities:
        cfg["access_control"] = access_control(spec.identities, mtls=spec.mtls)
    return cfg


def _write_private(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.write(fd, text.encode("utf-8"))
    finally:
        os.close(fd)
    os.chmod(tmp, 0o600)
    os.replace(tmp, path)


def write_zenoh_config(spec: ProcessSpec, out: str | Path) -> list[Path]:
    """Write the process's config to ``out`` (mode 0600: it holds a password).

    A listener's user/password dictionary is written into the credentials directory too
    (``NAME.users``, mode 0600), where the config refers to it.

    Parameters
    ----------
    spec : ProcessSpec
    out : str or Path
        The JSON5 file to write.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ConfigError, service.security.certs.CredentialsError
        As :func:`zenoh_config`.
    """
    cfg = zenoh_config(spec)
    out = Path(out)
    who = spec.own_identity()
    scope = f" of {who.machine}" if who.machine else ""
    if who.sensors:
        scope += f" (sensors {', '.join(who.sensors)})"
    header = (
        f"// Zenoh config of {spec.role} {spec.name!r}{scope}, "
        "written by `clearmon deploy config`.\n"
        "// It holds this process's password: keep it private (mode 0600), like its key.\n"
    )
    if spec.identities:
        header += (
            "// Listener: admits only "
            + ", ".join(f"{i.name} ({i.role})" for i in spec.identities)
            + "; access control denies by default.\n"
        )
    written = []
    if spec.identities:
        d = dictionary_path(spec.credentials, spec.name)
        _write_private(d, dictionary_text(spec.credentials, spec.identities))
        written.append(d)
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_private(out, header + json.dumps(cfg, indent=2) + "\n")
    written.append(out)
    return written
