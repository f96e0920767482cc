"""The API over HTTPS, and ``clearmon demo --secure`` end to end.

``clearmon api --tls-cert --tls-key`` serves HTTPS with a certificate of ``clearmon deploy
certs``: a client that trusts the plant CA gets its answers (the bearer token travels inside
TLS), plain HTTP on that port gets none, and a client trusting only the system CAs refuses
the certificate. ``clearmon demo --secure`` runs the demo's pipeline as a secured plant and
computes every window, like the plain demo; its temporary credentials are gone afterwards.
"""

from __future__ import annotations

import os
import re
import signal
import ssl
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from _util import free_port, wait_for

from clearmon.cli import main
from service.security.certs import write_credentials
from service.storage.reader import iter_records

pytestmark = pytest.mark.slow


def start(*args: str, log: Path) -> subprocess.Popen:
    fh = log.open("w")
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "clearmon.cli", *args],
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    finally:
        fh.close()


def test_api_serves_https_only_with_the_plant_certificate(tmp_path: Path) -> None:
    files = write_credentials(tmp_path / "creds", ["api"])["api"]
    port, token = free_port(), "s3cret-token-for-the-secured-demo-test"
    log = tmp_path / "api.log"
    p = start(
        "api",
        "--port",
        str(port),
        "--token",
        token,
        "--tls-cert",
        str(files.certificate),
        "--tls-key",
        str(files.key),
        "--connect",
        f"tcp/127.0.0.1:{free_port()}",  # no monitor: the API still serves
        log=log,
    )
    trusted = ssl.create_default_context(cafile=str(files.ca))
    url = f"https://127.0.0.1:{port}"
    try:

        def up() -> bool:
            assert p.poll() is None, log.read_text()
            try:
                return httpx.get(f"{url}/healthz", verify=trusted, timeout=2).status_code == 200
            except httpx.TransportError:
                return False

        assert wait_for(up, 30.0), log.read_text()
        auth = {"Authorization": f"Bearer {token}"}
        assert httpx.get(f"{url}/api/machines", verify=trusted, timeout=5).status_code == 401
        r = httpx.get(f"{url}/api/machines", verify=trusted, headers=auth, timeout=5)
        assert r.status_code == 200 and r.json() == [], r.text
        with pytest.raises(httpx.ConnectError, match="CERTIFICATE_VERIFY_FAILED"):
            httpx.get(f"{url}/healthz", timeout=5)  # system CAs only: the plant CA is unknown
        with pytest.raises(httpx.TransportError):
            httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=5)  # no plain HTTP
        assert f"dashboard at https://127.0.0.1:{port}/" in log.read_text()
    finally:
        p.send_signal(signal.SIGINT)
        code = p.wait(30)
    assert code == 0, log.read_text()


def test_api_refuses_half_a_tls_setting(tmp_path: Path, caplog) -> None:
    files = write_credentials(tmp_path / "creds", ["api"])["api"]
    assert main(["api", "--port", str(free_port()), "--tls-cert", str(files.certificate)]) == 2
    assert "--tls-cert and --tls-key go together" in caplog.text
    missing = str(tmp_path / "nope.key")
    argv = ["api", "--tls-cert", str(files.certificate), "--tls-key", missing]
    assert main(argv) == 2
    assert f"cannot read {missing}" in caplog.text


def test_demo_secure_until_done(tmp_path: Path) -> None:
    port, data = free_port(), tmp_path / "data"
    flags = ["--secure", "--until-done", "--records", "4", "--port", str(port)]
    p = subprocess.run(
        [sys.executable, "-m", "clearmon.cli", "demo", *flags, "--data-dir", str(data)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = p.stdout
    assert p.returncode == 0, out[-3000:] + p.stderr[-3000:]
    assert f"dashboard at https://127.0.0.1:{port}/" in out
    assert "all 4 windows computed" in out
    m = re.search(r"credentials in (\S+), ", out)
    assert m, out
    assert not Path(m.group(1)).exists()  # the temporary credentials are removed
    rows = [ln.split() for ln in out.splitlines() if re.match(r"^B\d\s+(msb_se|rms)", ln)]
    assert len(rows) == 12 and all(r[-1] == "4" for r in rows), out
    recs = list(iter_records(data / "mcap"))
    assert len({(r.bearing, r.window_start_ns) for r in recs}) == 4 * 6
    api_log = (data / "run" / "api.log").read_text()
    assert f"dashboard at https://127.0.0.1:{port}/" in api_log
