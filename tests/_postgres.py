"""A real PostgreSQL server for the historian's tests: a throwaway cluster in a temporary
directory, listening on 127.0.0.1 only (a free port) and on a unix socket in that directory.

The binaries are found under ``/usr/lib/postgresql/*/bin`` (Debian's layout; ``.ci/run``
installs the ``postgresql`` package when there are none). ``initdb`` refuses to run as root,
so as root the cluster runs as the ``postgres`` system user (``runuser``) in a directory
owned by it. Without PostgreSQL the tests skip through :func:`_ci.require` (a failure under
``CI=true``).
"""

from __future__ import annotations

import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from _ci import require

PG_GLOB = "/usr/lib/postgresql/*/bin"


def find_bindir() -> Path | None:
    """The newest ``/usr/lib/postgresql/<version>/bin`` holding ``initdb`` (None: none)."""
    found = [p for p in Path("/").glob(PG_GLOB.lstrip("/")) if (p / "initdb").is_file()]

    def version(p: Path) -> tuple[int, ...]:
        return tuple(int(x) for x in p.parent.name.split(".") if x.isdigit())

    return max(found, key=version) if found else None


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PostgresServer:
    """One cluster: :meth:`start`, :meth:`stop` (``mode="immediate"``: as if it crashed) and
    :attr:`url` of its database ``clearmon``."""

    def __init__(self, bindir: Path, base: Path, user: str | None) -> None:
        self.bindir = bindir
        self.base = base
        self.data = base / "data"
        self.user = user  # run as this system user (when we are root)
        self.port = _free_port()
        self.running = False

    @property
    def url(self) -> str:
        return self.database_url("clearmon")

    def database_url(self, name: str) -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{name}"

    def _run(self, *args: str) -> subprocess.CompletedProcess[str]:
        cmd = [str(self.bindir / args[0]), *args[1:]]
        if self.user is not None:
            cmd = ["runuser", "-u", self.user, "--", *cmd]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)

    def init(self) -> None:
        r = self._run(
            "initdb", "-D", str(self.data), "-U", "postgres", "-A", "trust", "-E", "UTF8",
            "--locale=C", "--no-sync",
        )  # fmt: skip
        if r.returncode != 0:
            raise RuntimeError(f"initdb failed: {r.stderr.strip()[-2000:]}")

    def start(self) -> None:
        opts = (
            f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.base} "
            "-c fsync=off -c full_page_writes=off -c max_connections=40"
        )
        r = self._run(
            "pg_ctl", "-D", str(self.data), "-l", str(self.base / "server.log"), "-w",
            "-t", "60", "-o", opts, "start",
        )  # fmt: skip
        if r.returncode != 0:
            log = (self.base / "server.log").read_text(errors="replace")[-2000:]
            raise RuntimeError(f"pg_ctl start failed: {r.stderr.strip()} {log}")
        self.running = True

    def stop(self, mode: str = "fast") -> None:
        if self.running:
            self._run("pg_ctl", "-D", str(self.data), "-m", mode, "-w", "stop")
            self.running = False

    def create_database(self, name: str = "clearmon") -> str:
        """(Re)create an empty database; return its URL."""
        import psycopg

        with psycopg.connect(self.database_url("postgres"), autocommit=True) as conn:
            conn.execute(f"DROP DATABASE IF EXISTS {name}")
            conn.execute(f"CREATE DATABASE {name}")
        return self.database_url(name)


@contextmanager
def postgres_server() -> Iterator[PostgresServer]:
    """A started server with an empty database ``clearmon``; stopped and removed on exit.

    Skips the test (fails it under ``CI=true``) when PostgreSQL is not installed, or when
    running as root without a ``postgres`` user.
    """
    bindir = find_bindir()
    require(bindir is not None, f"PostgreSQL is not installed (no initdb under {PG_GLOB})")
    assert bindir is not None
    user = None
    if os.geteuid() == 0:
        try:
            pw = pwd.getpwnam("postgres")
        except KeyError:
            pw = None
        require(pw is not None, "running as root and there is no 'postgres' user for initdb")
        assert pw is not None
        user = "postgres"
    base = Path(tempfile.mkdtemp(prefix="clearmon-pg-"))
    if user is not None:
        os.chown(base, pw.pw_uid, pw.pw_gid)
    server = PostgresServer(bindir, base, user)
    try:
        server.init()
        server.start()
        server.create_database()
        yield server
    finally:
        server.stop("immediate")
        shutil.rmtree(base, ignore_errors=True)
