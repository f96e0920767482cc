"""API throughput: requests/s and latency of a bearing's trend (838 points) and health, served
by the real API over HTTP, against a minimal FastAPI endpoint returning the same JSON bytes
from memory, served the same way in the same run.

Set-up, all on loopback:

- a real :class:`service.monitor.Monitor` in this process (Zenoh listener on
  ``tcp/127.0.0.1:<free port>``, no MCAP), whose trend history is seeded with 838
  :class:`~schemas.records.IndicatorRecord` s per bearing of a small machine (the machine of
  :mod:`bench.bench_e2e`);
- ``clearmon api`` in a separate process (uvicorn, the Zenoh session it opens connects to the
  monitor): the real API;
- ``python -m bench.bench_api --minimal-server PORT DIR`` in a separate process: uvicorn with
  a FastAPI app whose two routes (same paths) return the bytes the real API answered, from
  memory (``async def`` returning a pre-built ``Response``: the ceiling of FastAPI here);
- a second ``clearmon api`` with ``--cache-s 0``, measured against the same minimal server:
  every request asks the monitor, which is what a request costs when a new record arrived
  since the previous one (the ``*_uncached`` figures);
- one keep-alive ``httpx`` client in this process sends sequential requests.

After a warm-up, the two servers are measured in alternating blocks of ``n`` requests
(``repeat`` blocks each), so a noisy neighbour hits both alike. Per endpoint: req/s of each
block (median, min, max), latency p50/p99 over every request, and the ratio
API / minimal of paired blocks (median, min, max). Goal: ratio >= 0.5.

Run: ``python -m bench.bench_api [--quick]`` or ``clearmon bench``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from clearmon.processes import stop_process

REPO = Path(__file__).resolve().parents[1]
#: Trend points per bearing (a long run-to-failure history).
POINTS = 838
T0_NS = 1_700_000_000 * 10**9
HOP_NS = 10 * 10**9


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(pred: Callable[[], bool], timeout_s: float, what: str, step: float = 0.05) -> None:
    """Poll ``pred`` until true; RuntimeError naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(step)
    raise RuntimeError(f"timed out after {timeout_s:g} s waiting for {what}")


def seed_records(machine: Any, n: int = POINTS) -> list[Any]:
    """``n`` indicator records per bearing: a slowly growing, slightly noisy run."""
    import numpy as np

    from schemas.records import BearingIndicators, IndicatorRecord

    rng = np.random.default_rng(1)
    out = []
    for b in machine.bearings:
        for k in range(n):
            g = 1.0 + 3.0 * (k / n) ** 2
            e = 1.0 + 0.05 * rng.standard_normal(6)
            out.append(
                IndicatorRecord(
                    machine=machine.machine,
                    sensor=machine.sensors[0].id,
                    bearing=b.id,
                    window_start_ns=T0_NS + k * HOP_NS,
                    window_s=machine.indicator.window_s,
                    rpm=machine.reference_speed_rpm,
                    first_seq=10 * k,
                    last_seq=10 * k + 9,
                    monitor="bench",
                    indicators=BearingIndicators(
                        msb_se=float(1e-4 * g * g * e[0]),
                        msb_coherence=float(min(0.2 * g * e[1], 1.0)),
                        bpfo_envelope=float(0.01 * g * e[2]),
                        rms=float(0.5 * (1 + 0.1 * g) * e[3]),
                        kurtosis=float(3.0 * e[4]),
                        crest_factor=float(4.0 * e[5]),
                        peak=float(2.0 * g),
                    ),
                )
            )
    return out


@contextmanager
def quiet_http_log() -> Iterator[None]:
    """Silence httpx's per-request INFO lines (``clearmon bench`` logs at INFO)."""
    logger = logging.getLogger("httpx")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


@contextmanager
def server_process(args: list[str], url: str, ready_path: str) -> Iterator[str]:
    """A server process (``python -m ...``) that answers 200 on ``ready_path``; stopped with
    SIGINT (then killed) on exit."""
    import httpx

    err = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(
        [sys.executable, "-m", *args],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=err,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:

        def up() -> bool:
            if proc.poll() is not None:
                err.seek(0)
                raise RuntimeError(f"{' '.join(args[:2])} exited: {err.read()[-2000:]}")
            try:
                return httpx.get(url + ready_path, timeout=2).status_code == 200
            except httpx.TransportError:
                return False

        wait_until(up, 60.0, f"{args[0]} on {url}", step=0.1)
        yield url
    finally:
        stop_process(proc, signal.SIGINT, name=args[0])
        err.close()


@contextmanager
def real_api(zenoh_port: int, cache_s: float | None = None) -> Iterator[str]:
    """``clearmon api`` on a free port, connected to the monitor at ``zenoh_port``
    (``cache_s``: its ``--cache-s``; None: the default)."""
    port = free_port()
    args = ["clearmon.cli", "--log-level", "WARNING", "api", "--port", str(port)]
    args += ["--connect", f"tcp/127.0.0.1:{zenoh_port}"]
    if cache_s is not None:
        args += ["--cache-s", str(cache_s)]
    with server_process(args, f"http://127.0.0.1:{port}", "/readyz") as url:
        yield url


@contextmanager
def seeded_monitor(machine: Any, n_points: int = POINTS) -> Iterator[tuple[Any, int]]:
    """A running monitor of ``machine`` on a free loopback port, history seeded."""
    from service.monitor import Monitor, MonitorSettings
    from service.zenoh_io import loopback_options

    port = free_port()
    settings = MonitorSettings(monitor_id="bench", status_interval_s=1.0, load_history=False)
    with Monitor(machine, loopback_options(port, serve=True), settings) as mon:
        if n_points:
            mon.history.extend(seed_records(machine, n_points))
        yield mon, port


# ---- the minimal server -----------------------------------------------------------------------
def minimal_app(bodies: dict[str, bytes]) -> Any:
    """A FastAPI app answering each path of ``bodies`` with its bytes (JSON), from memory."""
    from fastapi import FastAPI, Response

    app = FastAPI(openapi_url=None, docs_url=None, redoc_url=None)

    def route(body: bytes) -> Callable[[], Any]:
        async def endpoint() -> Response:
            return Response(content=body, media_type="application/json")

        return endpoint

    for path, body in bodies.items():
        app.add_api_route(path, route(body), methods=["GET"])

    @app.get("/healthz")
    async def healthz() -> Response:
        return Response(content=b'{"status":"ok"}', media_type="application/json")

    return app


def minimal_main(port: int, body_dir: Path) -> int:
    """Serve :func:`minimal_app` over the files of ``body_dir`` (``index.json``: path -> file)
    with the uvicorn settings of ``clearmon api``."""
    import uvicorn

    index = json.loads((body_dir / "index.json").read_text())
    bodies = {path: (body_dir / name).read_bytes() for path, name in index.items()}
    uvicorn.run(
        minimal_app(bodies),
        host="127.0.0.1",
        port=port,
        log_level="warning",
        access_log=False,
        timeout_graceful_shutdown=3,
    )
    return 0


@contextmanager
def minimal_server(bodies: dict[str, bytes]) -> Iterator[str]:
    """The minimal server in its own process, serving ``bodies``."""
    with tempfile.TemporaryDirectory(prefix="clearmon-bench-") as d:
        index = {}
        for i, (path, body) in enumerate(bodies.items()):
            name = f"body{i}.json"
            (Path(d) / name).write_bytes(body)
            index[path] = name
        (Path(d) / "index.json").write_text(json.dumps(index))
        port = free_port()
        args = ["bench.bench_api", "--minimal-server", str(port), d]
        with server_process(args, f"http://127.0.0.1:{port}", "/healthz") as url:
            yield url


# ---- measurement ------------------------------------------------------------------------------
def _block(client: Any, url: str, n: int) -> tuple[float, list[float]]:
    """``n`` sequential GETs: (requests/s, latencies in s)."""
    lat = []
    t0 = time.perf_counter()
    for _ in range(n):
        t = time.perf_counter()
        r = client.get(url)
        lat.append(time.perf_counter() - t)
        if r.status_code != 200:
            raise RuntimeError(f"GET {url}: {r.status_code} {r.text[:300]}")
    return n / (time.perf_counter() - t0), lat


def _pct(x: list[float], q: float) -> float:
    s = sorted(x)
    return s[min(len(s) - 1, max(0, round(q / 100 * (len(s) - 1))))]


def _summary(rates: list[float], lat: list[float]) -> dict[str, float]:
    return {
        "req_s": statistics.median(rates),
        "req_s_min": min(rates),
        "req_s_max": max(rates),
        "p50_ms": 1e3 * _pct(lat, 50),
        "p99_ms": 1e3 * _pct(lat, 99),
    }


def measure_pair(
    api_url: str, minimal_url: str, paths: dict[str, str], n: int, repeat: int, warmup: int
) -> dict[str, Any]:
    """Alternating blocks against both servers, per named path; figures and ratios."""
    import httpx

    out: dict[str, Any] = {}
    with httpx.Client(timeout=30) as api, httpx.Client(timeout=30) as mini:
        for name, path in paths.items():
            for c, base in ((api, api_url), (mini, minimal_url)):
                _block(c, base + path, warmup)
            rates: dict[str, list[float]] = {"api": [], "minimal": []}
            lats: dict[str, list[float]] = {"api": [], "minimal": []}
            for r in range(repeat):
                order = [("api", api, api_url), ("minimal", mini, minimal_url)]
                for who, c, base in order if r % 2 == 0 else order[::-1]:
                    rate, lat = _block(c, base + path, n)
                    rates[who].append(rate)
                    lats[who].extend(lat)
            ratios = [a / m for a, m in zip(rates["api"], rates["minimal"], strict=True)]
            out[name] = {
                "api": _summary(rates["api"], lats["api"]),
                "minimal": _summary(rates["minimal"], lats["minimal"]),
                "ratio": statistics.median(ratios),
                "ratio_min": min(ratios),
                "ratio_max": max(ratios),
            }
    return out


def run(quick: bool = False, tiny: bool = False) -> dict:
    """Measure; returns absolute req/s and latencies of both servers and their ratios.

    ``quick``: fewer requests and repeats; ``tiny``: a handful of requests (smoke test).
    """
    import httpx

    from bench.bench_e2e import small_machine

    if tiny:
        n, repeat, warmup = 5, 2, 3
    elif quick:
        n, repeat, warmup = 40, 5, 20
    else:
        n, repeat, warmup = 150, 7, 50
    machine = small_machine()
    m, b = machine.machine, machine.bearings[0].id
    paths = {
        "trend": f"/api/machines/{m}/bearings/{b}/trend?indicator=msb_se&limit={POINTS}",
        "health": f"/api/machines/{m}/bearings/{b}/health",
    }
    with (
        quiet_http_log(),
        seeded_monitor(machine) as (_mon, zport),
        real_api(zport) as api_url,
        real_api(zport, cache_s=0) as uncached_url,
    ):
        bodies = {}
        for path in paths.values():
            r = httpx.get(api_url + path, timeout=30)
            if r.status_code != 200:
                raise RuntimeError(f"GET {path}: {r.status_code} {r.text[:300]}")
            bodies[path.split("?")[0]] = r.content
        trend = json.loads(bodies[paths["trend"].split("?")[0]])
        if len(trend["points"]) != POINTS:
            raise RuntimeError(f"trend has {len(trend['points'])} points, expected {POINTS}")
        with minimal_server(bodies) as mini_url:
            res = measure_pair(api_url, mini_url, paths, n, repeat, warmup)
            # every request asks the monitor (a new record before each poll, or --cache-s 0)
            miss = measure_pair(uncached_url, mini_url, paths, n, repeat, warmup)
    for name, fig in miss.items():
        res[f"{name}_uncached"] = fig
    res["trend"]["bytes"] = len(bodies[paths["trend"].split("?")[0]])
    res["health"]["bytes"] = len(bodies[paths["health"].split("?")[0]])
    return {
        "points": POINTS,
        "requests_per_block": n,
        "repeat": repeat,
        **res,
        "goals": {"ratio": 0.5},
    }


def main(argv: list[str] | None = None) -> int:
    """Print the figures as JSON (or serve the minimal endpoint with ``--minimal-server``)."""
    p = argparse.ArgumentParser(prog="python -m bench.bench_api")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--minimal-server", nargs=2, metavar=("PORT", "DIR"))
    a = p.parse_args(argv)
    if a.minimal_server:
        return minimal_main(int(a.minimal_server[0]), Path(a.minimal_server[1]))
    from bench._timing import machine_info

    print(json.dumps({"machine": machine_info(), "api": run(quick=a.quick)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
